"""The arm process: DM driver + follower + watchdog for one arm, at 120 Hz; in sim mode also the emulator.

`ArmController` is the per-tick logic (usable in-process, as the tests do); `run_arm_node` is the process:
it subscribes to the leader's `command` (latest value wins) and, if configured, the pedal (reset button),
and publishes `{side}_arm` (`ArmState`) every tick.

Settings: `spd_hw._node_settings.ArmSettings`. Backend `emulated` runs the DM emulator on a virtual bus inside
this process, on its own thread (python-can's virtual bus is in-process), and obeys `sim_control`: a publisher
of `sim_fault` (`SimFault`: drop_feedback, motor_error, garbage_frames) for fault-injection runs; backend
`can` opens `can_interface`/`can_channel`. The joint limits are enforced once, here, by the follower
(`ArmFollower.track` clips every goal into the limits shrunk by `limit_margin_rad` before the driver puts it
on CAN); nothing upstream (leader, command source) needs to clip.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time

import can
import numpy as np

from spd_hw import _dm_motor as dm_motor
from spd_hw._arm_model import ArmDynamics, arm_model
from spd_hw._can_bus import CanBusConfig, open_bus
from spd_hw._dm_driver import DmArmDriver, DriverConfig
from spd_hw._emulator import DmMotorEmulator, EmulatorConfig
from spd_hw._errors import MalformedMessage
from spd_hw._follower import ArmFollower
from spd_hw._launcher import GraphConfig
from spd_hw._messages import ArmState, HandState, JointCommand, PedalState, Safety, SimFault
from spd_hw._node import Node
from spd_hw._node_settings import ArmSettings
from spd_hw._watchdog import FAULT_CODES, Watchdog
from spd_sim import joints

_log = logging.getLogger(__name__)


class ArmController:
    """Driver + follower + watchdog of one arm. Call `tick()` at the follower rate."""

    def __init__(
        self,
        side: str,
        driver: DmArmDriver,
        follower: ArmFollower,
        watchdog: Watchdog,
    ):
        self.side = side
        self.driver = driver
        self.follower = follower
        self.watchdog = watchdog
        self.last_command_ns = 0
        self.q_goal: np.ndarray | None = None
        self.rejected_commands = 0
        """Leader commands refused by `command` (non-finite or not (6,)); the last good one holds."""

    def start(self) -> None:
        """Enable the motors and hold the measured pose with gravity compensation right away."""
        self.driver.enable()
        st = self.driver.state()
        self.follower.reset_reference(st.q_rad)
        c = self.follower.track(None, st.q_rad, st.dq_rad_s)
        self.driver.set_mit(c.p_rad, c.v_rad_s, c.kp, c.kd, c.tau_nm)

    def command(self, q_arm_rad: np.ndarray, t_ns: int, source: str = "caller") -> bool:
        """A new leader command (6,) [rad] for this arm, with its header time. A command that is not 6 finite
        numbers is refused (False, counted in `rejected_commands`, logged with `source`): the last good
        command holds, and its age still runs, so without a good one for `command_timeout_s` the watchdog
        takes the arm to its safe state (stale_command)."""
        try:
            q = np.asarray(q_arm_rad, float)
            ok = q.shape == (6,) and bool(np.all(np.isfinite(q)))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            self.rejected_commands += 1
            if self.rejected_commands == 1 or self.rejected_commands % 100 == 0:
                _log.error(
                    "%s arm: refused command #%d from %s (not 6 finite numbers)",
                    self.side,
                    self.rejected_commands,
                    source,
                )
            return False
        self.q_goal = q.copy()
        self.last_command_ns = t_ns
        return True

    def reset(self) -> None:
        """Operator reset: clear errors, re-enable, hold the measured pose, wait for a fresh command."""
        if not self.watchdog.safe_state:
            return
        if self.driver.state().fault:  # a failed servo loop latches until the arm process restarts
            _log.error(
                "%s arm: reset refused: %s (restart the arm process)", self.side, self.driver.state().fault
            )
            return
        self.driver.clear_errors()
        self.watchdog.reset(time.monotonic_ns())
        self.last_command_ns, self.q_goal = 0, None
        self.start()

    def tick(self, now_ns: int | None = None) -> ArmState:
        """One follower tick; an exception in it sends the driver into its fail-safe sequence (damping, then
        disabled), trips the watchdog (`internal`) and still returns the arm's state."""
        try:
            return self._tick(now_ns)
        except Exception as e:
            _log.exception("%s arm: controller tick failed: fail-safe", self.side)
            self.driver.failsafe(f"controller: {type(e).__name__}: {e}")
            self.watchdog.trip(time.monotonic_ns(), "internal", f"controller: {type(e).__name__}: {e}")
            st = self.driver.state()
            return ArmState(
                q_rad=st.q_rad,
                dq_rad_s=st.dq_rad_s,
                tau_nm=st.tau_nm,
                q_target_rad=st.q_rad,
                motor_state=st.status,
                temp_mosfet_c=st.temp_mosfet_c,
                temp_rotor_c=st.temp_rotor_c,
                safety=np.uint8(self.watchdog.safety),
                fault=np.uint8(FAULT_CODES[self.watchdog.fault]),
                command_t_ns=np.int64(self.last_command_ns),
            )

    def _tick(self, now_ns: int | None = None) -> ArmState:
        now_ns = time.monotonic_ns() if now_ns is None else now_ns
        st = self.driver.state()
        wd = self.watchdog
        fault = "none"
        if not wd.safe_state:
            fault = wd.check(now_ns, self.last_command_ns, st)
        safety = wd.update(now_ns, fault)
        if safety == Safety.DAMPED:
            c = self.follower.damped()
            self.driver.set_mit(c.p_rad, c.v_rad_s, c.kp, c.kd, c.tau_nm)
            q_target = c.p_rad
        elif safety == Safety.OFF:
            self.driver.disable()
            q_target = st.q_rad
        else:
            if self.q_goal is not None:
                wd.activate()
            c = self.follower.track(
                self.q_goal if wd.safety == Safety.ACTIVE else None, st.q_rad, st.dq_rad_s
            )
            self.driver.set_mit(c.p_rad, c.v_rad_s, c.kp, c.kd, c.tau_nm)
            q_target = c.p_rad
        return ArmState(
            q_rad=st.q_rad,
            dq_rad_s=st.dq_rad_s,
            tau_nm=st.tau_nm,
            q_target_rad=q_target,
            motor_state=st.status,
            temp_mosfet_c=st.temp_mosfet_c,
            temp_rotor_c=st.temp_rotor_c,
            safety=np.uint8(wd.safety),
            fault=np.uint8(FAULT_CODES[wd.fault]),
            command_t_ns=np.int64(self.last_command_ns),
        )

    def shutdown(self, now_ns: int | None = None) -> None:
        """Damped hold for `damped_hold_s`, then torque off (the SIGTERM path)."""
        now_ns = time.monotonic_ns() if now_ns is None else now_ns
        self.watchdog.trip(now_ns, "shutdown", "process stopping")
        t_end = time.monotonic() + self.watchdog.config.damped_hold_s
        while time.monotonic() < t_end and self.watchdog.safety == Safety.DAMPED:
            self.tick()
            time.sleep(self.follower.dt_s)
        self.driver.disable()
        time.sleep(0.02)  # a few servo cycles of disable frames


@dataclasses.dataclass
class SimArm:
    """The emulated arm of sim mode: emulator + its bus + the driver's bus (same virtual channel)."""

    emulator: DmMotorEmulator
    driver_bus: can.BusABC

    @classmethod
    def create(cls, side: str, channel: str, config: EmulatorConfig = EmulatorConfig()) -> SimArm:
        emu_bus = can.Bus(interface="virtual", channel=channel)
        emulator = DmMotorEmulator(emu_bus, dm_motor.YAM_PRO_MOTORS, arm_model(side), config).start()
        return cls(emulator, can.Bus(interface="virtual", channel=channel))

    def close(self) -> None:
        self.emulator.stop()
        self.emulator.bus.shutdown()
        self.driver_bus.shutdown()


def garbage_frames(channel: str, stop: threading.Event, seed: int = 0, rate_hz: float = 2000.0) -> None:
    """Send garbage on a virtual channel until `stop`: random ids and data, short frames on the reply ids,
    error and extended frames (never a motor's command id: that would be a command, not garbage)."""
    rng = np.random.default_rng(seed)
    bus = can.Bus(interface="virtual", channel=channel)
    cmd_ids = {m.can_id for m in dm_motor.YAM_PRO_MOTORS}
    try:
        while not stop.is_set():
            kind = rng.integers(4)
            if kind == 0:
                arb = int(rng.integers(0x20, 0x7FF))
                msg = can.Message(arbitration_id=arb, data=rng.bytes(8), is_extended_id=False)
            elif kind == 1:
                arb = int(rng.choice([m.reply_id for m in dm_motor.YAM_PRO_MOTORS]))
                msg = can.Message(
                    arbitration_id=arb, data=rng.bytes(int(rng.integers(0, 8))), is_extended_id=False
                )
            elif kind == 2:
                msg = can.Message(
                    arbitration_id=int(rng.integers(0, 1 << 29)), data=rng.bytes(8), is_extended_id=True
                )
            else:
                msg = can.Message(is_error_frame=True, arbitration_id=0, data=b"")
            if msg.arbitration_id not in cmd_ids or msg.is_extended_id:
                bus.send(msg)
            time.sleep(1.0 / rate_hz)
    finally:
        bus.shutdown()


def run_arm_node(name: str, settings: ArmSettings, graph: GraphConfig) -> int:
    side = settings.side
    sim = settings.backend == "emulated"
    node = Node.for_process(name, graph.run_dir)
    sim_arm = None
    if sim:
        channel = f"spd-{side}-arm"
        sim_arm = SimArm.create(side, channel)
        bus = sim_arm.driver_bus
    else:
        bus = open_bus(
            CanBusConfig(
                interface=settings.can_interface,
                channel=settings.can_channel or ("can0" if side == "left" else "can1"),
            )
        )
    fcfg = settings.follower
    driver = DmArmDriver(bus, dm_motor.YAM_PRO_MOTORS, DriverConfig())
    follower = ArmFollower(side, ArmDynamics(arm_model(side)), fcfg)
    watchdog = Watchdog(follower.limits_rad, settings.watchdog)
    ctl = ArmController(side, driver, follower, watchdog)
    ctl.start()
    leader_subs = [node.subscribe(p, [JointCommand.TOPIC]) for p in settings.leader]
    pedal = node.subscribe(settings.pedal, [PedalState.TOPIC]) if settings.pedal else None
    # The hand's finger pose shifts the payload's centre of mass: keep the gravity model's hand posed.
    hand = node.subscribe(settings.hand, [HandState.topic(side)]) if settings.hand else None
    topic = ArmState.topic(side)
    arm_slice = joints.arm_slice(side)
    control = node.subscribe(settings.sim_control, [SimFault.topic(side)]) if settings.sim_control else None
    garbage_stop = threading.Event()
    last_reset = False

    def apply_fault(f: SimFault) -> None:
        kind = {v: k for k, v in SimFault.KINDS.items()}.get(int(f.kind))
        on = bool(f.active)
        _log.warning("sim fault %s %s (joint %d)", kind, "on" if on else "off", int(f.joint))
        if kind == "drop_feedback":
            sim_arm.emulator.drop_feedback = on
        elif kind == "motor_error" and on:
            sim_arm.emulator.inject_error(int(f.joint), dm_motor.MotorStatus.OVER_CURRENT)
        elif kind == "garbage_frames":
            garbage_stop.set()
            if on:
                garbage_stop.clear()
                threading.Thread(target=garbage_frames, args=(channel, garbage_stop), daemon=True).start()

    def tick() -> None:
        nonlocal last_reset
        if control is not None:
            for msg in control.poll():
                try:
                    apply_fault(SimFault.from_message(msg))
                except MalformedMessage as e:
                    control.rejects.reject(e)
        for sub in leader_subs:
            if sub.poll():
                got = sub.get(JointCommand.TOPIC, JointCommand)
                if got is not None and got[1] > ctl.last_command_ns:
                    ctl.command(got[0].q_rad[arm_slice], got[1], source=sub.rejects.where)
        if hand is not None and hand.poll():
            got = hand.get(HandState.topic(side), HandState)
            if got is not None:
                follower.dynamics.set_hand_q(got[0].q_rad)
                if sim_arm is not None:  # the emulated arm carries the same finger pose
                    sim_arm.emulator.set_hand_ctrl(got[0].q_rad)
        if pedal is not None and pedal.poll():
            got = pedal.get(PedalState.TOPIC, PedalState)
            pressed = got[0].pressed("reset") if got else False
            if pressed and not last_reset:
                ctl.reset()
            last_reset = pressed
        node.publish_msg(ctl.tick(), topic=topic)

    def stats() -> dict:
        st = ctl.driver.state()
        out = {
            "servo_cycles": ctl.driver.cycles,
            "servo_overruns": ctl.driver.overruns,
            "can_replies": st.replies,
            "can_sent": st.commands_sent,
            "can_garbage": st.garbage_frames,
            "can_foreign": st.foreign_frames,
            "safety": Safety.NAMES[watchdog.safety],
            "fault": watchdog.fault,
            "fault_detail": watchdog.fault_detail,
            "servo_fault": st.fault,
            "rejected_commands": ctl.rejected_commands + st.rejected_commands,
            "watchdog_events": [dataclasses.asdict(e) for e in watchdog.events],
        }
        if sim_arm is not None:
            out["emulator_steps"] = sim_arm.emulator.steps
        return out

    node.stats_hook = stats
    node.on_stop.append(ctl.shutdown)
    try:
        node.spin(fcfg.rate_hz, tick)
    finally:
        garbage_stop.set()
        ctl.driver.close()
        if sim_arm is not None:
            sim_arm.close()
        else:
            bus.shutdown()
        node.close()
    return 0
