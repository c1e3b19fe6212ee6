"""The one policy step: queue of action chunks, held command, the filter between policy and command, 60 Hz
interpolation. The filter here is a recording stand-in with a speed limit (spd-hw's `JointSpeedClamp` is
tested with this loop where both meet: apps' policy node test and the cross-package rollout test)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spd_sim import ClosedLoop, HoldPolicy, joints
from spd_sim.rates import TICKS_PER_POLICY_STEP, TRAIN_HZ

N = joints.NUM_JOINTS


class ChunkPolicy:
    """Returns chunk i (`chunks[i]`, (n, 56) or None) on its i-th step; records what it was given."""

    def __init__(self, chunks, image_every: int = 8):
        self.chunks = list(chunks)
        self.image_every = image_every
        self.k = 0
        self.calls: list[tuple[np.ndarray, np.ndarray, float, bool]] = []
        self.resets = 0

    def reset(self) -> None:
        self.k = 0
        self.resets += 1

    def is_image_step(self) -> bool:
        return self.k % self.image_every == 0

    def step(self, q_rad, prev_action_rad, t_s, images):
        self.calls.append((np.array(q_rad), np.array(prev_action_rad), t_s, images is not None))
        out = self.chunks[self.k] if self.k < len(self.chunks) else None
        self.k += 1
        return out


class SpeedLimit:
    """A `CommandFilter`: each joint moves at most `max_step_rad` from the previous command; records calls."""

    def __init__(self, max_step_rad: float = np.inf):
        self.max_step_rad = max_step_rad
        self.calls: list[tuple[np.ndarray, np.ndarray, float]] = []

    def safe_command(self, a_rad, prev_rad, dt_s):
        self.calls.append((np.array(a_rad), np.array(prev_rad), dt_s))
        safe = prev_rad + np.clip(a_rad - prev_rad, -self.max_step_rad, self.max_step_rad)
        return safe, int(np.count_nonzero(np.abs(safe - a_rad) > 1e-12))


def _chunk(*values: float) -> np.ndarray:
    return np.array([np.full(N, v) for v in values])


def test_a_chunk_is_queued_a_new_one_replaces_its_rest_and_an_empty_queue_holds_the_command():
    policy = ChunkPolicy([_chunk(1, 2, 3), None, _chunk(10, 11), None, None])
    clamp = SpeedLimit()
    loop = ClosedLoop(policy, clamp)
    loop.reset(np.zeros(N))
    out = [loop.step(np.zeros(N), None)[0] for _ in range(5)]
    assert out == [1, 2, 10, 11, 11]  # chunk 1's third action dropped; step 5 holds 11
    assert [c[2] for c in clamp.calls] == [1 / TRAIN_HZ] * 5
    # the policy sees the previous command and the time since the reset
    assert [c[1][0] for c in policy.calls] == [0, 1, 2, 10, 11]
    assert [c[2] for c in policy.calls] == [k / TRAIN_HZ for k in range(5)]


def test_the_first_step_starts_from_the_measured_pose_and_reset_starts_over():
    policy = ChunkPolicy([_chunk(0.5)] * 4)
    loop = ClosedLoop(policy, SpeedLimit(max_step_rad=0.1))
    q0 = np.full(N, 0.2)
    loop.reset(q0)
    np.testing.assert_allclose(loop.step(q0, None), 0.3)  # 0.2 + the 0.1 limit, not from zero
    np.testing.assert_array_equal(policy.calls[0][1], q0)
    assert loop.counts == {"policy_steps": 1, "image_steps": 0, "clamped": N}
    assert loop.clamped_fraction == 1.0
    loop.reset(np.zeros(N))
    assert policy.resets == 2 and loop.counts["policy_steps"] == 0
    np.testing.assert_allclose(loop.step(np.zeros(N), None), 0.1)
    assert policy.calls[-1][2] == 0.0


def test_step_before_reset_is_refused():
    with pytest.raises(RuntimeError, match="reset"):
        ClosedLoop(ChunkPolicy([]), SpeedLimit()).step(np.zeros(N), None)


def test_ticks_run_a_step_every_policy_period_and_ask_for_images_on_image_steps_only():
    policy = ChunkPolicy([_chunk(1.0)] * 20, image_every=4)
    loop = ClosedLoop(policy, SpeedLimit())
    asked = []
    for _ in range(8 * TICKS_PER_POLICY_STEP):
        asked.append(loop.needs_images())
        loop.tick(np.zeros(N), np.zeros((3, 168, 224, 3), np.uint8) if asked[-1] else None)
    assert loop.counts["policy_steps"] == 8 and loop.counts["image_steps"] == 2
    steps_with_images = [i // TICKS_PER_POLICY_STEP for i, a in enumerate(asked) if a]
    assert steps_with_images == [0, 4]
    assert [c[3] for c in policy.calls] == [k % 4 == 0 for k in range(8)]


@settings(max_examples=60, deadline=None)
@given(
    targets=st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=12),
    max_step=st.floats(0.01, 1.0),
    q0=st.floats(-1.0, 1.0),
)
def test_ticks_interpolate_so_no_tick_moves_more_than_its_share_of_the_step_limit(targets, max_step, q0):
    """Property: whatever chunks the policy sends, each 60 Hz command moves at most max_step / ticks per
    step from the one before, starting at the measured pose, and lands on the step's command."""
    policy = ChunkPolicy([_chunk(t) for t in targets], image_every=1000)
    loop = ClosedLoop(policy, SpeedLimit(max_step_rad=max_step))
    prev = np.full(N, q0)
    for i in range(len(targets) * TICKS_PER_POLICY_STEP):
        cmd = loop.tick(np.full(N, q0), None)
        assert np.all(np.abs(cmd - prev) <= max_step / TICKS_PER_POLICY_STEP + 1e-12)
        if (i + 1) % TICKS_PER_POLICY_STEP == 0:
            np.testing.assert_array_equal(cmd, loop.prev_rad)
        prev = cmd


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0), min_size=N, max_size=N))
def test_the_hold_policy_commands_the_measured_joints_and_never_asks_for_images(q):
    q = np.array(q)
    policy = HoldPolicy()
    loop = ClosedLoop(policy, SpeedLimit())
    loop.reset(q)
    assert policy.resets == 1 and not policy.is_image_step()
    for _ in range(3):
        assert np.array_equal(loop.step(q, None), q)
    assert np.array_equal(policy.step(q, q, 0.0, None), q[None])
    with pytest.raises(ValueError, match=r"\(56,\)"):
        policy.step(q[:-1], q, 0.0, None)
