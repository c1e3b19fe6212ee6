import numpy as np

from spd_data._contact_cuts import ContactCutConfig, contact_free_runs, kept_spans


def _contact(pattern: list[tuple[bool, float]]) -> np.ndarray:
    """Concatenate (touching, seconds) runs at 30 Hz into a (T, 2) flag array (left hand only)."""
    rows = [np.full(round(s * 30), on) for on, s in pattern]
    c = np.concatenate(rows)
    return np.stack([c, np.zeros_like(c)], axis=1)


def test_contact_free_runs_are_found_on_either_hand():
    c = np.array([[1, 0], [0, 0], [0, 0], [0, 1], [0, 0]], bool)
    assert contact_free_runs(c) == [(1, 3), (4, 5)]


def test_a_run_of_more_than_10_s_without_contact_is_cut_keeping_1_s_each_side():
    c = _contact([(True, 5), (False, 12), (True, 5)])
    assert kept_spans(c) == [(0, 150 + 30), (150 + 360 - 30, 660)]


def test_a_run_of_10_s_or_less_is_kept():
    c = _contact([(True, 5), (False, 10), (True, 5)])
    assert kept_spans(c) == [(0, 600)]


def test_long_contact_free_start_and_end_are_cut_entirely():
    c = _contact([(False, 15), (True, 4), (False, 11)])
    assert kept_spans(c) == [(450 - 30, 450 + 120 + 30)]  # 1 s of approach and retreat stay


def test_episode_without_any_contact_keeps_nothing_and_short_spans_are_dropped():
    assert kept_spans(_contact([(False, 30)])) == []
    c = _contact([(False, 12), (True, 0.5), (False, 12)])
    assert kept_spans(c, ContactCutConfig(keep_s=0.0, min_span_s=1.0)) == []
