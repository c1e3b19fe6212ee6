"""Trials in the target domain: `scene_config` reaches the scene of the scripted operator, the policy rollout
and the evaluation protocol, and the recorded task sample rebuilds the target-domain scene."""

from __future__ import annotations

import numpy as np
import pytest

from spd_sim import HoldPolicy, SceneConfig, TargetDomain, reconstruct, reset_task
from spd_vr import EvalConfig, TrialResult, evaluate_policies, rollout, run_scripted_episode

TARGET = SceneConfig(domain=TargetDomain())


def is_target(sample: dict) -> bool:
    return any(k.startswith("domain/") for k in sample["values"])


def test_a_scripted_episode_runs_and_records_in_the_target_domain(tmp_path):
    from spd_data import read_sim_episode

    scenes = []
    r = run_scripted_episode(
        "mugs_hang_mug",
        2,
        tmp_path,
        max_duration_s=0.05,
        scene_config=TARGET,
        on_tick=lambda op, command: scenes.append(op.scene),
    )
    assert r.n_ticks == 3 and r.path is not None
    sample = read_sim_episode(r.path).task_sample
    assert is_target(sample)
    source, _ = reset_task("mugs_hang_mug", 2)
    assert not np.array_equal(scenes[0].model.cam_pos, source.model.cam_pos)
    assert np.array_equal(reconstruct(sample).model.cam_pos, scenes[0].model.cam_pos)
    plain = run_scripted_episode("mugs_hang_mug", 2, tmp_path / "source", max_duration_s=0.05)
    assert not is_target(read_sim_episode(plain.path).task_sample)


class _NoClamp:
    def safe_command(self, a_rad, prev_rad, dt_s):
        return np.asarray(a_rad), 0


def test_a_policy_rollout_runs_in_the_target_domain(tmp_path):
    from spd_data import RenderError, read_sim_episode

    path = tmp_path / "r.h5"
    try:
        r = rollout(
            HoldPolicy(),
            "bottles_toss_in_bin",
            1,
            clamp=_NoClamp(),
            duration_s=0.1,
            record_path=path,
            scene_config=TARGET,
        )
    except RenderError as e:  # the rollout builds a CPU renderer even when the policy takes no images
        pytest.skip(f"no OpenGL context here: {e}")
    assert r.n_steps == 3
    assert is_target(read_sim_episode(path).task_sample)


def test_evaluate_policies_passes_the_eval_config_scene_config_to_every_rollout(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib", reason="evaluate_policies draws the stage plot: spd-vr[plot]")
    from spd_vr import _evaluation

    configs = []

    def fake_rollout(policy, task, seed, *, clamp, duration_s, record_path, scene_config):
        configs.append(scene_config)
        return TrialResult(task, seed, 1, 3, 1, False, False, 60, 0.1, None)

    monkeypatch.setattr(_evaluation, "rollout", fake_rollout)
    evaluate_policies(
        {"a": "A"},
        ["mugs_hang_mug"],
        EvalConfig(trials=2, scene_config=TARGET),
        clamp=_NoClamp(),
        out_dir=tmp_path,
    )
    assert configs == [TARGET, TARGET]
    assert EvalConfig().scene_config == SceneConfig()
