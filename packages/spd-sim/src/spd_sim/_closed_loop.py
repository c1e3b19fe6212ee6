"""A policy's closed loop on the 56-D robot, sim or real: observation -> policy -> queued action chunk ->
joint-speed clamp -> command. Defined once; the sim rollout (`spd_vr.rollout`, `spd eval`) and the real
robot's policy node (`spd deploy --real`) both drive their policy through `ClosedLoop`.

    loop = ClosedLoop(policy, clamp=spd_hw.JointSpeedClamp())
    loop.reset(q_rad)                                   # measured joints (56,) [rad]: the first prev_action
    command = loop.step(q_rad, images)                  # one 30 Hz policy step  -> (56,) [rad]
    command = loop.tick(q_rad, images)                  # or one 60 Hz tick (interpolated between steps)

Per 30 Hz policy step k (`spd_sim.rates`: `TRAIN_HZ`, `TICKS_PER_POLICY_STEP` control ticks per step):

    images  = the K cameras (K, 168, 224, 3) uint8 when `needs_images()` (the policy's image steps), else None
    actions = policy.step(q, prev_action, t = k / 30 s, images) -> (n, 56) next actions [rad], or None
    queue   = actions when given (a new chunk replaces what is left of the old one)
    a       = queue.pop(0), or prev_action when the queue ran dry (the command is held)
    command = clamp.safe_command(a, prev_action, 1/30 s)   joint limits, then joint speed (`CommandFilter`)

`step` returns that command (a sim rollout holds it over the step's ticks, as the training grid does);
`tick` runs a step on every `TICKS_PER_POLICY_STEP`-th call and interpolates linearly from the previous
command to the new one over the step's ticks, so each control tick stays within the speed clamp too (the
real robot's 60 Hz command stream). The first step starts from the measured pose (prev_action = q), so the
command never jumps.

Why here, in spd-sim: the loop needs only numpy and the robot conventions this package defines once
(`spd_sim.joints`, `spd_sim.rates`), and every user of it imports spd-sim already. spd-policy would pull
torch into spd-vr's collection and must not pull MuJoCo itself; spd-hw would pull ZeroMQ and CAN into
spd-vr. So nothing here imports a policy or a robot: the policy is any `ClosedLoopPolicy` (spd-policy's
`PolicyRuntime`, a `spd serve` client, a scripted test policy) and the clamp any `CommandFilter`
(spd-hw's `JointSpeedClamp`, the one clamp).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from spd_sim import joints
from spd_sim.rates import TICKS_PER_POLICY_STEP, TRAIN_HZ


class ClosedLoopPolicy(Protocol):
    """The 30 Hz policy step interface (spd-policy's `PolicyRuntime` has it)."""

    def reset(self) -> None:
        """Start a new episode (clears the policy's history)."""

    def is_image_step(self) -> bool:
        """Whether the next `step` needs the camera images."""

    def step(
        self, q_rad: np.ndarray, prev_action_rad: np.ndarray, t_s: float, images: np.ndarray | None
    ) -> np.ndarray | None:
        """Measured joints (56,) [rad], previous command (56,) [rad], time since the reset [s], images
        (K, 168, 224, 3) uint8 on image steps (else None) -> (n, 56) next actions [rad], or None to keep
        the queued ones."""


class HoldPolicy:
    """The do-nothing baseline: every step returns the measured joints as a one-action chunk, never asks for
    images. Its evaluation row (`spd eval --baseline`) is the progress a task gives for holding still: the floor a
    trained policy is read against. Also the stand-in policy of tests. `resets` counts `reset` calls."""

    def __init__(self) -> None:
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def is_image_step(self) -> bool:
        return False

    def step(
        self, q_rad: np.ndarray, prev_action_rad: np.ndarray, t_s: float, images: np.ndarray | None
    ) -> np.ndarray:
        """(1, 56) [rad]: the measured joints `q_rad` (56,)."""
        q = np.asarray(q_rad, dtype=np.float64)
        if q.shape != (joints.NUM_JOINTS,):
            raise ValueError(f"q_rad must have shape ({joints.NUM_JOINTS},), got {q.shape}")
        return q[None].copy()


class CommandFilter(Protocol):
    """The safety filter between policy and robot (spd-hw's `JointSpeedClamp`)."""

    def safe_command(self, a_rad: np.ndarray, prev_rad: np.ndarray, dt_s: float) -> tuple[np.ndarray, int]:
        """(command (56,) [rad] within the joint limits and speed limits from `prev_rad` over `dt_s` [s],
        how many joints the speed limit changed)."""


class ClosedLoop:
    """One policy in closed loop: `reset(q)`, then `step` per 30 Hz policy step or `tick` per 60 Hz tick.

    `counts`: policy steps, image steps (steps given images) and clamped joint commands since the reset.
    """

    def __init__(self, policy: ClosedLoopPolicy, clamp: CommandFilter):
        self.policy = policy
        self.clamp = clamp
        self.prev_rad: np.ndarray | None = None
        """(56,) the last command [rad] (after the clamp); None before the first reset."""
        self._start_rad: np.ndarray | None = None  # the command before it (`tick`'s interpolation start)
        self._queue: list[np.ndarray] = []
        self._k = 0  # policy steps since the reset
        self._tick_in_step = 0
        self.counts = {"policy_steps": 0, "image_steps": 0, "clamped": 0}

    def reset(self, q_rad: np.ndarray) -> None:
        """New episode from the measured joints `q_rad` (56,) [rad]: the policy's reset, an empty queue."""
        self.policy.reset()
        self.prev_rad = np.asarray(q_rad, np.float64).copy()
        self._start_rad = self.prev_rad
        self._queue = []
        self._k = 0
        self._tick_in_step = 0
        self.counts = {"policy_steps": 0, "image_steps": 0, "clamped": 0}

    @property
    def clamped_fraction(self) -> float:
        """Fraction of joint commands (steps x 56 joints) since the reset that the speed limit changed."""
        return self.counts["clamped"] / max(self.counts["policy_steps"] * joints.NUM_JOINTS, 1)

    def needs_images(self) -> bool:
        """Whether the next `step` (or the next `tick` that runs a step) must be given the camera images."""
        return self._tick_in_step == 0 and self.policy.is_image_step()

    def step(self, q_rad: np.ndarray, images: np.ndarray | None) -> np.ndarray:
        """One 30 Hz policy step from the measured joints `q_rad` (56,) [rad]; returns the command (56,)."""
        if self.prev_rad is None:
            raise RuntimeError("ClosedLoop.step before reset(q_rad): the first step needs the measured pose")
        actions = self.policy.step(q_rad, self.prev_rad, self._k / TRAIN_HZ, images)
        if actions is not None:
            self._queue = [np.asarray(a, np.float64) for a in np.asarray(actions)]
        a = self._queue.pop(0) if self._queue else self.prev_rad
        safe, n_clamped = self.clamp.safe_command(a, self.prev_rad, 1.0 / TRAIN_HZ)
        self.counts["policy_steps"] += 1
        self.counts["image_steps"] += int(images is not None)
        self.counts["clamped"] += int(n_clamped)
        self._start_rad, self.prev_rad = self.prev_rad, np.asarray(safe, np.float64)
        self._k += 1
        return self.prev_rad.copy()

    def tick(self, q_rad: np.ndarray, images: np.ndarray | None) -> np.ndarray:
        """One 60 Hz tick: a policy step on every `TICKS_PER_POLICY_STEP`-th tick (the first call resets
        from `q_rad` if `reset` was not called); returns the command (56,) interpolated towards the step's."""
        if self.prev_rad is None:
            self.reset(q_rad)
        if self._tick_in_step == 0:
            self.step(q_rad, images)
        self._tick_in_step = (self._tick_in_step + 1) % TICKS_PER_POLICY_STEP
        frac = (self._tick_in_step or TICKS_PER_POLICY_STEP) / TICKS_PER_POLICY_STEP
        return self._start_rad + frac * (self.prev_rad - self._start_rad)
