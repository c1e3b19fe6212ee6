"""Cross-package: spd-vr's closed-loop rollout drives a policy through spd-hw's speed clamp, renders the
cameras on image steps only, and records every tick through spd-data's writer."""

from __future__ import annotations

import os

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from spd_data import read_sim_episode
from spd_hw import JointSpeedClamp
from spd_sim import joints
from spd_sim.rates import ACTION_CHUNK, IMAGE_EVERY_STEPS, TRAIN_HZ
from spd_vr import rollout


class ReachPolicy:
    """Asks, on every image step, for a chunk that puts every joint `offset_rad` from where it is now: far
    more than the clamp lets through in 1/30 s, so the clamp must hold each step back."""

    def __init__(self, offset_rad: float):
        self.offset_rad = offset_rad
        self.k = 0
        self.calls: list[tuple[int, float, tuple | None]] = []

    def reset(self) -> None:
        self.k = 0
        self.calls = []

    def is_image_step(self) -> bool:
        return self.k % IMAGE_EVERY_STEPS == 0

    def step(self, q_rad, prev_action_rad, t_s, images):
        image_step = self.is_image_step()
        self.calls.append(
            (self.k, t_s, None if images is None else (images.shape, images.dtype, images.std()))
        )
        self.k += 1
        if not image_step:
            return None
        return np.repeat((np.asarray(q_rad) + self.offset_rad)[None], ACTION_CHUNK, axis=0)


def test_rollout_clamps_every_command_and_shows_images_on_image_steps(tmp_path):
    clamp = JointSpeedClamp(arm_rad_s=1.0, hand_rad_s=3.0)
    policy = ReachPolicy(offset_rad=0.5)
    r = rollout(policy, "jenga_tower_extract", 2, clamp=clamp, duration_s=0.6, record_path=tmp_path / "r.h5")
    assert r.n_steps == 18 and r.max_score == 3 and r.stage_names == ("pushed out", "pulled free", "on top")
    assert [c[0] for c in policy.calls] == list(range(18))
    assert [c[1] for c in policy.calls] == [k / TRAIN_HZ for k in range(18)]
    with_images = [c[0] for c in policy.calls if c[2] is not None]
    assert with_images == [0, 8, 16]
    for _k, _t, (shape, dtype, std) in (c for c in policy.calls if c[2] is not None):
        assert shape == (3, 168, 224, 3) and dtype == np.uint8 and std > 5
    assert r.clamped_fraction > 0.5  # most joints are held back (some sit at a joint limit instead)

    ep = read_sim_episode(tmp_path / "r.h5")
    assert ep.complete and ep.n_ticks == 2 * r.n_steps
    cmd = ep.command
    np.testing.assert_array_equal(cmd[0::2], cmd[1::2])  # each command held over the step's two ticks
    per_step = np.abs(np.diff(cmd[0::2], axis=0))
    assert np.all(per_step <= clamp.limits_rad_s() / TRAIN_HZ + 1e-9)
    lo, hi = joints.JOINT_LIMITS_RAD[:, 0], joints.JOINT_LIMITS_RAD[:, 1]
    assert np.all(cmd >= lo - 1e-9) and np.all(cmd <= hi + 1e-9)
    # the arms did move toward the target at the clamp's speed
    assert np.allclose(per_step[:, joints.LEFT_ARM].max(axis=0), 1.0 / TRAIN_HZ)
