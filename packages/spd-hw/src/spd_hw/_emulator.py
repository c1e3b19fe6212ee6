"""A DM motor emulator on a python-can bus: answers frames as DM firmware does, joints driven by MuJoCo.

Per motor, like the firmware:
    - ENABLE -> status OK (refused while an error is latched); DISABLE -> status DISABLED, no torque;
      CLEAR_ERROR -> clears a latched error (status DISABLED); SAVE_ZERO -> current position becomes 0.
    - Every frame addressed to the motor (command or special) gets one reply on id + 0x10.
    - MIT command while enabled: torque = kp (p - q) + kd (v - dq) + tau_ff, clamped to +-T_MAX, applied
      continuously (each physics step, with the current q and dq).
    - Command timeout: enabled and no MIT command for `command_timeout_s` (400 ms) -> damping mode
      (torque = -timeout_kd * dq) and status LOST_COMMUNICATION, until the next command.
    - Errors (`inject_error`): latched; torque off; the reply carries the error state.
Physics: `spd_hw._arm_model.arm_model(side)` stepped in real time at the model's 480 Hz on the emulator's
own thread; motor torques enter as `qfrc_applied`. The simulated arm starts parked at `q0_rad` (home), as
if resting on a support, and physics runs from the first ENABLE on (a disabled real arm rests on its
stops; a simulated one in mid-air would fall before the driver is up). Fault switches for tests: `drop_feedback` (stop
replying), `inject_error`.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Sequence

import can
import mujoco
import numpy as np

from spd_hw import _dm_motor as dm_motor
from spd_hw._arm_model import ArmModel, home_arm_q_rad
from spd_hw._dm_motor import MotorSpec, MotorStatus

_log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class EmulatorConfig:
    command_timeout_s: float = 0.4
    """DM firmware's communication timeout (register CAN_TIMEOUT); 400 ms on the YAM."""
    timeout_kd_nm_s_per_rad: float = 1.0
    """Damping the firmware applies after a timeout."""
    ambient_c: float = 35.0
    max_catch_up_steps: int = 8
    """At most this many physics steps per wake-up when the thread fell behind (then time slips)."""


@dataclasses.dataclass
class _Motor:
    spec: MotorSpec
    enabled: bool = False
    error: int = 0
    timed_out: bool = False
    last_cmd_ns: int = 0
    cmd: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    zero_rad: float = 0.0
    tau_nm: float = 0.0
    rotor_c: float | None = None
    """Rotor temperature [degC] the motor reports (None: ambient, or 130 in a rotor over-temperature error)."""

    @property
    def status(self) -> int:
        if self.error:
            return self.error
        if not self.enabled:
            return MotorStatus.DISABLED
        return MotorStatus.LOST_COMMUNICATION if self.timed_out else MotorStatus.OK


class DmMotorEmulator:
    """Emulate `motors` (joint i of the arm = motors[i]) on `bus`, joints simulated by `arm`."""

    def __init__(
        self,
        bus: can.BusABC,
        motors: Sequence[MotorSpec],
        arm: ArmModel,
        config: EmulatorConfig = EmulatorConfig(),
        q0_rad: np.ndarray | None = None,
    ):
        self.bus = bus
        self.arm = arm
        self.config = config
        self.motors = [_Motor(m) for m in motors]
        self._by_id = {m.can_id: i for i, m in enumerate(motors)}
        self.model = arm.model
        self.data = mujoco.MjData(self.model)
        q0 = home_arm_q_rad(arm.side) if q0_rad is None else np.asarray(q0_rad)
        self.data.qpos[arm.arm_qpos_adr] = q0
        # Hand fingers hold their (home) pose on their position actuators.
        self.data.ctrl[arm.hand_actuator_ids] = self.data.qpos[arm.hand_qpos_adr]
        mujoco.mj_forward(self.model, self.data)
        self.lock = threading.Lock()
        self.drop_feedback = False
        self.ever_enabled = False
        self.frames_rx = 0
        self.frames_tx = 0
        self.steps = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="dm-emulator", daemon=True)

    def start(self) -> DmMotorEmulator:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def heat(self, joint_index: int, rotor_c: float | None) -> None:
        """Make one motor report a rotor temperature [degC] without an error state (None: back to ambient)."""
        with self.lock:
            self.motors[joint_index].rotor_c = rotor_c

    def inject_error(self, joint_index: int, status: MotorStatus) -> None:
        """Latch an error state on one motor (torque off until CLEAR_ERROR)."""
        with self.lock:
            self.motors[joint_index].error = int(status)
            self.motors[joint_index].enabled = False

    def q_rad(self) -> np.ndarray:
        with self.lock:
            return self.data.qpos[self.arm.arm_qpos_adr].copy()

    def set_hand_ctrl(self, q_hand_rad: np.ndarray) -> None:
        with self.lock:
            self.data.ctrl[self.arm.hand_actuator_ids] = q_hand_rad

    # Thread ---------------------------------------------------------------------------------------------
    def _run(self) -> None:
        dt_ns = round(self.model.opt.timestep * 1e9)
        t_sim_ns = time.monotonic_ns()
        try:
            while not self._stop.is_set():
                msg = self.bus.recv(timeout=0.0)  # answer what is queued first, as the firmware would
                while msg is not None:
                    self._on_frame(msg)
                    msg = self.bus.recv(timeout=0.0)
                now = time.monotonic_ns()
                due = (now - t_sim_ns) // dt_ns
                if due > 0:
                    n = min(int(due), self.config.max_catch_up_steps)
                    for _ in range(n):
                        self._step(now)
                    t_sim_ns = t_sim_ns + n * dt_ns if n == due else now  # slip when far behind
                timeout = max(0.0, (t_sim_ns + dt_ns - time.monotonic_ns()) * 1e-9)
                msg = self.bus.recv(timeout=timeout)
                if msg is not None:
                    self._on_frame(msg)
        except Exception:  # pragma: no cover
            _log.exception("DM emulator crashed")

    def _step(self, now_ns: int) -> None:
        with self.lock:
            if not self.ever_enabled:
                return  # parked: the arm rests at its start pose until a motor is first enabled
            d = self.data
            q = d.qpos[self.arm.arm_qpos_adr]
            dq = d.qvel[self.arm.arm_dof_adr]
            for i, m in enumerate(self.motors):
                lim = m.spec.limits
                if m.error or not m.enabled:
                    tau = 0.0
                else:
                    m.timed_out = now_ns - m.last_cmd_ns > self.config.command_timeout_s * 1e9
                    qm, dqm = self._motor_q(i, q[i]), m.spec.direction * dq[i]
                    if m.timed_out:
                        tau = -self.config.timeout_kd_nm_s_per_rad * dqm
                        tau = float(np.clip(tau, -lim.t_max_nm, lim.t_max_nm))
                    else:
                        tau = float(dm_motor.mit_torque_nm(*m.cmd, qm, dqm, lim.t_max_nm))
                m.tau_nm = tau
                d.qfrc_applied[self.arm.arm_dof_adr[i]] = m.spec.direction * tau
            mujoco.mj_step(self.model, d)
            self.steps += 1

    def _motor_q(self, i: int, q_joint: float) -> float:
        m = self.motors[i]
        return m.spec.direction * q_joint + m.spec.zero_offset_rad - m.zero_rad

    def _on_frame(self, msg: can.Message) -> None:
        i = self._by_id.get(msg.arbitration_id)
        if i is None or msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.dlc != 8:
            return  # not for a motor: the firmware ignores it
        self.frames_rx += 1
        data = bytes(msg.data)
        m = self.motors[i]
        now = time.monotonic_ns()
        with self.lock:
            special = dm_motor.SPECIAL_FRAMES.get(data)
            if special == "enable":
                if not m.error:
                    m.enabled, m.timed_out, m.last_cmd_ns = True, False, now
                    self.ever_enabled = True
            elif special == "disable":
                m.enabled = False
            elif special == "clear_error":
                m.error = 0
            elif special == "save_zero":
                m.zero_rad += self._motor_q(i, float(self.data.qpos[self.arm.arm_qpos_adr[i]]))
            elif m.enabled and not m.error:
                m.cmd = dm_motor.unpack_mit(data, m.spec.limits)
                m.last_cmd_ns = now
                m.timed_out = False
            q = float(self.data.qpos[self.arm.arm_qpos_adr[i]])
            dq = float(self.data.qvel[self.arm.arm_dof_adr[i]])
            p = dm_motor.wrap_position(self._motor_q(i, q), m.spec.limits.p_max_rad)
            t_rotor = 130.0 if m.error == MotorStatus.ROTOR_OVER_TEMPERATURE else self.config.ambient_c
            t_rotor = t_rotor if m.rotor_c is None else m.rotor_c
            t_mos = 130.0 if m.error == MotorStatus.MOSFET_OVER_TEMPERATURE else self.config.ambient_c
            reply = dm_motor.pack_reply(
                m.spec.can_id, m.status, p, m.spec.direction * dq, m.tau_nm, t_mos, t_rotor, m.spec.limits
            )
        if self.drop_feedback:
            return
        try:
            self.bus.send(can.Message(arbitration_id=m.spec.reply_id, data=reply, is_extended_id=False))
            self.frames_tx += 1
        except can.CanError:  # pragma: no cover
            pass
