"""`evaluate_policies(..., workers=N)`: trials in spawned processes give the serial run's rows and trials.json,
in its order, with progress reported in the parent; each trial depends on its seed alone."""

from __future__ import annotations

import functools
import importlib
import json
from pathlib import Path

import numpy as np
import pytest

from spd_vr._errors import InvalidConfigError
from spd_vr._evaluation import EvalConfig, evaluate_policies

TASK = "mugs_hang_mug"


class NoisyHold:
    """Holds the measured joints plus noise from its own generator (a stand-in for a flow-matching policy's
    sampling noise); `new_session(seed)` reseeds it, as spd-policy's PolicyRuntime does."""

    def __init__(self, scale: float, seed: int = 0):
        self.scale, self.seed = scale, seed
        self.rng = np.random.default_rng(seed)

    def new_session(self, seed: int | None = None) -> NoisyHold:
        return NoisyHold(self.scale, self.seed if seed is None else seed)

    def reset(self) -> None:
        pass

    def is_image_step(self) -> bool:
        return False

    def step(self, q_rad, prev_action_rad, t_s, images):
        return (np.asarray(q_rad, np.float64) + self.rng.normal(0.0, self.scale, 56))[None]


class UpCounter:
    """A command filter that passes commands through and counts joints commanded upwards as 'clamped', so
    every trial's `clamped_fraction` records its noise draws."""

    def safe_command(self, a_rad, prev_rad, dt_s):
        return np.asarray(a_rad), int((np.asarray(a_rad) > np.asarray(prev_rad)).sum())


@pytest.fixture
def stubs(monkeypatch):
    """This module under its plain name (spawned workers unpickle the stubs from it: pytest's importlib
    mode gives the module a name they cannot import; they inherit sys.path)."""
    monkeypatch.syspath_prepend(str(Path(__file__).parent))
    return importlib.import_module(Path(__file__).stem)


def _evaluate(out, workers, progress=None, stubs=None):
    hold, counter = (stubs.NoisyHold, stubs.UpCounter) if stubs else (NoisyHold, UpCounter)
    policies = {"factory": functools.partial(hold, 0.01), "instance": hold(0.02)}
    return evaluate_policies(
        policies,
        [TASK],
        EvalConfig(trials=3, duration_s=0.2),
        clamp=counter(),
        out_dir=out,
        workers=workers,
        on_trial=None if progress is None else (lambda d, t, n, r: progress.append((d, t, n, r.seed))),
    )


def _without_wall_time(trials: list[dict]) -> list[dict]:
    return [{k: v for k, v in t.items() if k != "wall_s"} for t in trials]


def test_two_workers_give_the_serial_rows_and_trials_in_order(tmp_path, stubs):
    pytest.importorskip("matplotlib", reason="evaluate_policies draws the stage plot: spd-vr[plot]")
    serial = _evaluate(tmp_path / "serial", 1, stubs=stubs)
    progress = []
    parallel = _evaluate(tmp_path / "parallel", 2, progress, stubs=stubs)
    assert [r.__dict__ for r in parallel.rows] == [r.__dict__ for r in serial.rows]
    a = json.loads((tmp_path / "serial" / "trials.json").read_text())
    b = json.loads((tmp_path / "parallel" / "trials.json").read_text())
    assert _without_wall_time(b) == _without_wall_time(a)
    assert [(t["policy"], t["seed"]) for t in b] == [(t["policy"], t["seed"]) for t in a]
    fractions = [t["clamped_fraction"] for t in a]
    assert len(set(fractions)) == len(fractions)  # every trial drew its own noise: the comparison has teeth
    assert [d for d, *_ in progress] == [1, 2, 3, 4, 5, 6] and {t for _, t, *_ in progress} == {6}
    assert sorted((n, s) for *_, n, s in progress) == sorted((t["policy"], t["seed"]) for t in a)


def test_a_trial_depends_on_its_seed_alone(tmp_path):
    pytest.importorskip("matplotlib", reason="evaluate_policies draws the stage plot: spd-vr[plot]")
    three = _evaluate(tmp_path / "three", 1).trials
    config = EvalConfig(trials=1, seed=three[2]["seed"], duration_s=0.2)
    last = evaluate_policies(
        {"instance": NoisyHold(0.02)}, [TASK], config, clamp=UpCounter(), out_dir=tmp_path / "one"
    ).trials
    assert (
        last[0]["clamped_fraction"] == [t for t in three if t["policy"] == "instance"][2]["clamped_fraction"]
    )


@pytest.mark.parametrize("workers", [0, -2, 1.5])
def test_bad_worker_counts_are_refused(tmp_path, workers):
    with pytest.raises(InvalidConfigError, match="workers must be a positive"):
        _evaluate(tmp_path, workers)
