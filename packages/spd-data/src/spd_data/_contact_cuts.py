"""Cutting spans without hand-object contact: runs longer than `max_no_contact_s` (10 s) are removed.

On the 30 Hz grid, a step has contact when either hand touches an object. A run of contact-free steps that
lasts more than `max_no_contact_s` is cut out, except `keep_s` next to the contact on each side (the reach
before a grasp and the retreat after a release stay; an episode's start and end count as a side only when
the run touches them, and then nothing is kept there). What remains is a list of kept [start, stop) spans;
each becomes its own training episode, so that no window crosses a cut. Spans shorter than `min_span_s`
are dropped. Episodes without contact information (real episodes) are not cut.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from spd_sim.rates import TRAIN_HZ


@dataclasses.dataclass(frozen=True)
class ContactCutConfig:
    max_no_contact_s: float = 10.0
    """Contact-free runs longer than this are cut."""
    keep_s: float = 1.0
    """Kept on each side of a cut run next to a contact (approach / retreat)."""
    min_span_s: float = 1.0
    """Kept spans shorter than this are dropped."""
    hz: int = TRAIN_HZ


def contact_free_runs(contact: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) runs of steps where no hand touches an object; `contact` is (T,) or (T, 2) bool."""
    c = np.asarray(contact, dtype=bool)
    any_contact = c.any(axis=1) if c.ndim == 2 else c
    free = np.concatenate([[False], ~any_contact, [False]]).astype(np.int8)
    edges = np.diff(free)
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def kept_spans(contact: np.ndarray, config: ContactCutConfig = ContactCutConfig()) -> list[tuple[int, int]]:
    """[start, stop) spans of the (T,) or (T, 2) grid kept after cutting long contact-free runs."""
    n = int(np.asarray(contact).shape[0])
    max_steps = config.max_no_contact_s * config.hz
    keep = round(config.keep_s * config.hz)
    cuts = []
    for a, b in contact_free_runs(contact):
        if b - a > max_steps:
            cut_a = a if a == 0 else a + keep
            cut_b = b if b == n else b - keep
            if cut_b > cut_a:
                cuts.append((cut_a, cut_b))
    spans, pos = [], 0
    for a, b in cuts:
        if a > pos:
            spans.append((pos, a))
        pos = b
    if pos < n:
        spans.append((pos, n))
    min_steps = config.min_span_s * config.hz
    return [(a, b) for a, b in spans if b - a >= min_steps]
