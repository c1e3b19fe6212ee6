"""The real arms' control path as a scene's actuation: follower (PD + gravity comp, 120 Hz) -> DM motors.

    from spd_hw import FollowerActuation
    scene, _ = spd_sim.reset_task("mugs_hang_mug", 0, spd_sim.SceneConfig(actuation=FollowerActuation.factory()))
    scene.step(command_rad)        # (56,) joint targets, as with the position servos

An `spd_sim.Actuation`: with it the scene's 12 arm actuators are torque inputs and the robot carries its own
weight (no gravcomp), and each arm is driven by what drives the real one (`spd_hw._arm_node.ArmController`):
    follower  `ArmFollower.track` (`spd_hw._follower`): goal clipped into the limits shrunk by 0.02 rad,
              reference speed limit, gravity feed-forward from `ArmDynamics` (the one-arm model of
              `spd_hw._arm_model`, hand payload posed from the hand's measured joints), torque budget;
              every 480 / 120 = 4 physics steps, on the driver's latest reading, never on the true state.
    servo     the DM driver's 250 Hz cycle (`spd_hw._dm_driver`), on the physics step where sim time crosses
              each 4 ms boundary: the follower's latest command goes out in motor space and through the MIT
              frame encoding (`pack_mit` / `unpack_mit`: 16-bit position, 12-bit velocity, kp, kd, torque,
              each clamped to its range), and the reply comes back through the reply frame (16-bit position,
              12-bit velocity): that quantized reading is what the follower sees. (`WireRoundTrip`: the
              frames' round trip for 12 motors at once, pinned bitwise to the scalar
              `unpack_mit(pack_mit(..))` / `unpack_reply(pack_reply(..))` by the tests.)
    motor     every 480 Hz physics step, each motor applies its last received command at its own (exact)
              encoder reading: kp (p - q) + kd (v - dq) + tau_ff clamped to +-T_MAX of its model
              (`mit_torque_nm`, the DM emulator's law; DM4340 28 Nm on J1-J4, DM4310 10 Nm on J5-J6).
So a command reaches the motors at the next servo cycle, 0-4 ms after `set_command` (each 60 Hz tick starts on
a follower tick; on the robot the loops are not aligned: up to 8.3 + 4 ms), the follower reads state 0-4 ms
old, and the reference never moves faster than `FollowerConfig.max_speed_rad_s`.
Not modelled: the watchdog and fail-safe (no faults in sim), CAN bus load and loss, thread jitter (the
schedule is fixed by the physics step count, so a run is deterministic), position wrap (the arm's joint
range is far inside +-P_MAX = 12.5 rad).
Hands: the real Sharpa Wave hand is position-controlled by its vendor firmware, so the 22 hand joints per side
stay on the scene's position servos; their targets (clipped into the joint limits) are written on every
follower tick (120 Hz), as the hand process sends them.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import numpy as np

from spd_hw import _dm_motor as dm_motor
from spd_hw._arm_model import ArmDynamics, arm_model
from spd_hw._dm_motor import YAM_PRO_MOTORS, MotorSpec
from spd_hw._errors import ConfigError
from spd_hw._follower import ArmFollower, FollowerConfig, MitCommand
from spd_sim import Scene, actuator_ids, joints
from spd_sim.rates import SERVO_HZ, SIM_HZ


@dataclasses.dataclass(frozen=True)
class FollowerActuationConfig:
    """The real arm's control path, as spd-hw's arm process runs it (defaults: the YAM Pro's)."""

    follower: FollowerConfig = FollowerConfig()
    """Gains, reference speed and torque budget of `ArmFollower`; `rate_hz` must divide 480."""
    motors: tuple[MotorSpec, ...] = YAM_PRO_MOTORS
    """Motor map J1..J6 (model -> T_MAX and MIT ranges; direction, zero offset), the same on both arms."""
    servo_hz: float = SERVO_HZ
    """The DM driver's servo rate: commands go out and replies come back at this rate."""
    quantize: bool = True
    """Commands and replies through the DM frame encoding (False: exact floats, for comparison)."""

    def __post_init__(self) -> None:
        steps = SIM_HZ / self.follower.rate_hz
        if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise ConfigError(
                f"follower rate {self.follower.rate_hz} Hz must divide the {SIM_HZ} Hz physics rate "
                f"(e.g. 120, 240, 480)"
            )
        if not (0 < self.servo_hz <= SIM_HZ):
            raise ConfigError(f"servo_hz must be in (0, {SIM_HZ}] Hz, got {self.servo_hz}")
        if len(self.motors) != len(joints.ARM_JOINTS):
            raise ConfigError(f"an arm has {len(joints.ARM_JOINTS)} motors, got {len(self.motors)}")


class FollowerActuation:
    """`spd_sim.Actuation` through spd-hw's follower and the DM motor model (see the module docstring).

    After each `apply`: `torque_nm` (12,) the joint torques [Nm] written for the next physics step (left
    J1..J6, right J1..J6); `reading_q_rad` / `reading_dq_rad_s` (12,) what the driver last read;
    `followers[side]` the two `ArmFollower`s (their `q_ref` is the rate-limited reference)."""

    def __init__(self, scene: Scene, config: FollowerActuationConfig = FollowerActuationConfig()):
        dt = float(scene.model.opt.timestep)
        if abs(dt * SIM_HZ - 1.0) > 1e-9:
            raise ConfigError(f"FollowerActuation needs the {SIM_HZ} Hz physics step, the scene has {dt} s")
        self.config = config
        self.followers = {
            side: ArmFollower(side, ArmDynamics(arm_model(side)), config.follower) for side in joints.SIDES
        }
        act = actuator_ids(scene.model)
        self._arm_act = np.concatenate([act[joints.arm_slice(s)] for s in joints.SIDES])
        self._hand_act = np.concatenate([act[joints.hand_slice(s)] for s in joints.SIDES])
        self._arm_qpos = np.concatenate([scene.qpos_adr[joints.arm_slice(s)] for s in joints.SIDES])
        self._arm_dof = np.concatenate([scene.dof_adr[joints.arm_slice(s)] for s in joints.SIDES])
        self._hand_qpos = {s: scene.qpos_adr[joints.hand_slice(s)] for s in joints.SIDES}
        motors = config.motors * len(joints.SIDES)
        self._motors = motors
        self._direction = np.array([m.direction for m in motors])
        self._zero_rad = np.array([m.zero_offset_rad for m in motors])
        self._t_max_nm = np.array([m.limits.t_max_nm for m in motors])
        self._wire = dm_motor.WireRoundTrip([m.limits for m in motors])
        self._follower_every = round(SIM_HZ / config.follower.rate_hz)
        self._goal: np.ndarray | None = None
        self._step = 0
        self._sent = np.zeros((12, 5))  # the follower's latest command, joint space: p, v, kp, kd, tau_ff
        self._motor_cmd = np.zeros((12, 5))  # what each motor last received, motor space
        self.torque_nm = np.zeros(12)
        self.reading_q_rad = np.zeros(12)
        self.reading_dq_rad_s = np.zeros(12)

    @classmethod
    def factory(
        cls, config: FollowerActuationConfig = FollowerActuationConfig()
    ) -> Callable[[Scene], FollowerActuation]:
        """`SceneConfig(actuation=FollowerActuation.factory())`."""
        return functools.partial(cls, config=config)

    # spd_sim.Actuation ---------------------------------------------------------------------------------
    def reset(self, scene: Scene) -> None:
        """As `ArmController.start`: read the pose, re-anchor the reference there, hold it with gravity comp
        (the hold command is in the motors at once); the hands hold their current targets."""
        self._step = 0
        self._goal = None
        for f in self.followers.values():
            f.q_ref = None
        self._read(scene)
        self._follow(scene, hand_targets=False)
        self._deliver()
        self._torques(scene)

    def set_command(self, command_rad: np.ndarray) -> None:
        self._goal = np.array(command_rad, np.float64)

    def apply(self, scene: Scene) -> None:
        i = self._step
        if i > 0 and self._servo_tick(i):
            self._deliver()
            self._read(scene)
        if i > 0 and i % self._follower_every == 0:
            self._follow(scene, hand_targets=self._goal is not None)
        self._torques(scene)
        self._step += 1

    # The path ------------------------------------------------------------------------------------------
    def _servo_tick(self, i: int) -> bool:
        """Physics step i (from the reset) is the first at or after a servo cycle boundary."""
        hz = self.config.servo_hz
        return int(i * hz // SIM_HZ) > int((i - 1) * hz // SIM_HZ)

    def _follow(self, scene: Scene, hand_targets: bool) -> None:
        """One follower tick per arm on the driver's reading; the hands' targets go out with it."""
        for k, side in enumerate(joints.SIDES):
            f = self.followers[side]
            f.dynamics.set_hand_q(scene.data.qpos[self._hand_qpos[side]])
            sl = slice(6 * k, 6 * k + 6)
            goal = None if self._goal is None else self._goal[joints.arm_slice(side)]
            c: MitCommand = f.track(goal, self.reading_q_rad[sl], self.reading_dq_rad_s[sl])
            self._sent[sl] = np.stack([c.p_rad, c.v_rad_s, c.kp, c.kd, c.tau_nm], axis=1)
        if hand_targets:
            hand = np.concatenate([self._goal[joints.hand_slice(s)] for s in joints.SIDES])
            scene.data.ctrl[self._hand_act] = hand

    def _deliver(self) -> None:
        """A servo cycle's commands: joint -> motor space, through the MIT frame, into each motor."""
        d, z = self._direction, self._zero_rad
        p, v, kp, kd, tau = self._sent.T
        motor = np.stack([d * p + z, d * v, kp, kd, d * tau], axis=1)
        if self.config.quantize:
            motor = self._wire.command(motor)
        self._motor_cmd = motor

    def _read(self, scene: Scene) -> None:
        """A servo cycle's replies: each motor's position and velocity, through the reply frame."""
        d, z = self._direction, self._zero_rad
        p = d * scene.data.qpos[self._arm_qpos] + z
        v = d * scene.data.qvel[self._arm_dof]
        if self.config.quantize:
            p, v = self._wire.reply(p, v)
        self.reading_q_rad = d * (p - z)
        self.reading_dq_rad_s = d * v

    def _torques(self, scene: Scene) -> None:
        """Each motor's MIT law at its encoder reading, clamped to T_MAX; written as joint torques."""
        d, z = self._direction, self._zero_rad
        q = d * scene.data.qpos[self._arm_qpos] + z
        dq = d * scene.data.qvel[self._arm_dof]
        p, v, kp, kd, tau_ff = self._motor_cmd.T
        self.torque_nm = d * dm_motor.mit_torque_nm(p, v, kp, kd, tau_ff, q, dq, self._t_max_nm)
        scene.data.ctrl[self._arm_act] = self.torque_nm


__all__ = ["FollowerActuation", "FollowerActuationConfig"]
