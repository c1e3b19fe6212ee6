"""The scored, recorded trial skeleton shared by the scripted operator and the policy rollout."""

from __future__ import annotations

import numpy as np

from spd_vr import TrialResult, summarize_trials
from spd_vr._trial import SETTLE_S, run_trial


def _hold_home(n_ticks: int):
    """A source that holds the settled robot pose for `n_ticks` ticks, then ends the trial."""
    starts = []

    def start(scene):
        q = scene.qpos_robot.copy()
        starts.append(scene.data.time)
        return lambda tick: q if tick < n_ticks else None

    return start, starts


def test_a_source_that_ends_stops_the_trial_and_every_tick_is_recorded_from_the_settled_scene(tmp_path):
    from spd_data import read_sim_episode

    start, starts = _hold_home(12)
    ticks = []
    path = tmp_path / "t.h5"
    path.write_bytes(b"an older attempt")  # replaced: a trial is regenerated from its seed
    r = run_trial(
        "jenga_tower_extract",
        4,
        start=start,
        max_ticks=60,
        operator="test",
        record_path=path,
        on_tick=lambda t, c: ticks.append(t),
    )
    assert isinstance(r, TrialResult)
    assert r.n_ticks == 12 and ticks == list(range(12))
    assert r.max_score == 3 and r.stage_names == ("pushed out", "pulled free", "on top")
    assert r.score == r.stages_reached == 0 and not r.success and not r.reached_success
    assert r.n_steps == 0 and r.clamped_fraction == 0.0 and r.path == str(path)
    np.testing.assert_allclose(starts[0], SETTLE_S, atol=1e-9)  # the source starts on the settled scene
    ep = read_sim_episode(path)
    assert ep.complete and ep.n_ticks == 12
    assert ep.task_sample["task"] == "jenga_tower_extract" and ep.task_sample["seed"] == 4
    assert ep.versions["operator"] == "test"
    assert ep.actuation == "servo"  # the default SceneConfig: the model's position servos took the commands


class _ZeroArmTorques:
    """A stand-in `spd_sim.Actuation`: no torque on the arms, the hands' position targets as commanded."""

    def __init__(self, scene):
        self.command = None

    def reset(self, scene):
        self.command = scene.qpos_robot.copy()

    def set_command(self, command_rad):
        self.command = command_rad

    def apply(self, scene):
        from spd_sim import joints

        ctrl = np.array(self.command)
        for side in joints.SIDES:
            ctrl[joints.arm_slice(side)] = 0.0
        scene.data.ctrl[:56] = ctrl


def test_a_trial_under_another_actuation_records_its_name_and_replay_refuses_it(tmp_path):
    """The episode says how its commands reached the actuators; ctrl = command replay would silently be
    another trajectory, so it is refused up front, naming the actuation."""
    import pytest

    from spd_data import ReplayMismatchError, read_sim_episode, replay_sim_episode
    from spd_sim import SceneConfig, tasks

    start, _ = _hold_home(3)
    path = tmp_path / "t.h5"
    config = SceneConfig(actuation=_ZeroArmTorques)
    run_trial(
        "jenga_tower_extract",
        4,
        start=start,
        max_ticks=10,
        operator="test",
        record_path=path,
        scene_config=config,
    )
    ep = read_sim_episode(path)
    assert ep.actuation == "_ZeroArmTorques" and ep.n_ticks == 3
    with pytest.raises(ReplayMismatchError, match=r"actuation '_ZeroArmTorques', not 'servo'"):
        replay_sim_episode(ep, lambda sample: tasks.reconstruct(sample, config).model)


def test_max_ticks_bounds_a_source_that_never_ends_and_may_depend_on_the_scene():
    start, _ = _hold_home(10**9)
    r = run_trial("jenga_tower_extract", 4, start=start, max_ticks=lambda scene: 7, operator="test")
    assert r.n_ticks == 7 and r.path is None


def test_the_summary_counts_success_at_the_end_per_task():
    def trial(task, score, success):
        return TrialResult(task, 0, score, 3, score, success, success, 60, 0.1, None)

    summary = summarize_trials([trial("b", 3, True), trial("a", 0, False), trial("b", 1, False)])
    assert list(summary) == ["a", "b"]
    assert summary["b"] == {"episodes": 2, "success_rate": 0.5, "mean_score": 2.0, "max_score": 3}
