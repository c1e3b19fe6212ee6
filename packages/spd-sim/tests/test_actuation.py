"""`SceneConfig.actuation`: None leaves `Scene.step` bit for bit as the position servos; set, the scene hands
the command to the `Actuation` and lets it write the actuator inputs before every physics step."""

import dataclasses

import mujoco
import numpy as np
import pytest

import spd_sim
from spd_sim import Actuation, InvalidInputError, SceneConfig, joints
from spd_sim._actuation import arm_actuator_ids
from spd_sim.rates import SUBSTEPS_PER_CONTROL

SCENE = "mugs"


class RecordingActuation:
    """Holds the arms with a fixed torque and records every call (a stand-in for spd-hw's follower)."""

    def __init__(self, scene):
        self.calls: list[tuple] = []
        self.arm_act = arm_actuator_ids(scene.model)
        self.hand_act = np.setdiff1d(spd_sim.actuator_ids(scene.model), self.arm_act)

    def reset(self, scene):
        self.calls.append(("reset", float(scene.data.time)))

    def set_command(self, command_rad):
        self.calls.append(("set_command", np.array(command_rad)))

    def apply(self, scene):
        self.calls.append(("apply", float(scene.data.time)))
        scene.data.ctrl[self.arm_act] = 0.5
        scene.data.ctrl[self.hand_act] = spd_sim.home_qpos()[joints.hand_slice("left")].tolist() * 2


def _commands(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    lo, hi = joints.JOINT_LIMITS_RAD[:, 0], joints.JOINT_LIMITS_RAD[:, 1]
    # half of them past the limits: the clip is part of what must stay bitwise the same
    return [rng.uniform(lo - 0.3 * (hi - lo), hi + 0.3 * (hi - lo)) for _ in range(n)]


def test_a_recording_actuation_is_an_actuation():
    scene = spd_sim.build_scene(SCENE, 0, config=SceneConfig(actuation=RecordingActuation))
    assert isinstance(scene.actuation, Actuation)


def test_actuation_none_leaves_scene_step_bitwise_the_position_servos():
    """The reference is MuJoCo alone on the same compiled model: ctrl = clipped targets, 8 steps per tick."""
    scene = spd_sim.build_scene(SCENE, 0, config=SceneConfig(actuation=None))
    default = spd_sim.build_scene(SCENE, 0)
    for field in (
        "actuator_gainprm",
        "actuator_biasprm",
        "actuator_biastype",
        "actuator_ctrllimited",
        "body_gravcomp",
    ):
        assert np.array_equal(getattr(scene.model, field), getattr(default.model, field)), field
    assert scene.actuation is None
    ref = mujoco.MjData(scene.model)
    mujoco.mj_setState(scene.model, ref, scene.get_state(), mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_forward(scene.model, ref)
    for i, cmd in enumerate(_commands(12)):
        command = None if i % 4 == 3 else cmd  # None holds the last targets
        scene.step(command)
        if command is not None:
            ref.ctrl[: joints.NUM_JOINTS] = joints.clip_to_limits(command)
        mujoco.mj_step(scene.model, ref, nstep=SUBSTEPS_PER_CONTROL)
        state = np.empty(mujoco.mj_stateSize(scene.model, mujoco.mjtState.mjSTATE_INTEGRATION))
        mujoco.mj_getState(scene.model, ref, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        assert np.array_equal(scene.get_state(), state), f"tick {i}"


def test_with_an_actuation_the_arms_take_torque_and_carry_their_weight():
    scene = spd_sim.build_scene(SCENE, 0, config=SceneConfig(actuation=RecordingActuation))
    default = spd_sim.build_scene(SCENE, 0)
    m, m0 = scene.model, default.model
    arm = arm_actuator_ids(m)
    assert len(arm) == 12 and [m.actuator(i).name for i in arm] == [
        f"{s}_{j}" for s in joints.SIDES for j in joints.ARM_JOINTS
    ]
    assert np.array_equal(m.actuator_gainprm[arm, 0], np.ones(12))
    assert not np.any(m.actuator_gainprm[arm, 1:]) and not np.any(m.actuator_biasprm[arm])
    assert not np.any(m.actuator_ctrllimited[arm])
    assert np.array_equal(m.actuator_forcerange[arm], m0.actuator_forcerange[arm])  # the joints' own limits
    hands = np.setdiff1d(spd_sim.actuator_ids(m), arm)
    assert len(hands) == 44
    for field in ("actuator_gainprm", "actuator_biasprm", "actuator_ctrlrange"):
        assert np.array_equal(getattr(m, field)[hands], getattr(m0, field)[hands]), field
    robot = np.isin(m.body_rootid, scene.robot_root_ids)
    assert np.any(m0.body_gravcomp[robot]) and not np.any(m.body_gravcomp[robot])
    assert np.array_equal(m.body_gravcomp[~robot], m0.body_gravcomp[~robot])
    assert np.array_equal(m.body_mass, m0.body_mass)


def test_scene_step_hands_the_clipped_command_over_and_applies_before_every_physics_step():
    scene = spd_sim.build_scene(SCENE, 0, config=SceneConfig(actuation=RecordingActuation))
    act = scene.actuation
    assert [c[0] for c in act.calls] == ["reset"]  # built, then reset once by the scene
    act.calls.clear()
    cmd = _commands(1, seed=3)[0]
    t0 = float(scene.data.time)
    scene.step(cmd)
    kinds = [c[0] for c in act.calls]
    assert kinds == ["set_command"] + ["apply"] * SUBSTEPS_PER_CONTROL
    assert np.array_equal(act.calls[0][1], joints.clip_to_limits(cmd))
    dt = scene.model.opt.timestep
    assert [c[1] for c in act.calls[1:]] == pytest.approx([t0 + k * dt for k in range(SUBSTEPS_PER_CONTROL)])
    assert np.allclose(scene.data.ctrl[act.arm_act], 0.5)  # what apply wrote is what the physics used
    assert np.allclose(scene.data.actuator_force[act.arm_act], 0.5)
    act.calls.clear()
    scene.step(None, substeps=3)  # no command: the actuation keeps its last one
    assert [c[0] for c in act.calls] == ["apply"] * 3


def test_reset_and_set_state_re_anchor_the_actuation():
    scene = spd_sim.build_scene(SCENE, 0, config=SceneConfig(actuation=RecordingActuation))
    act = scene.actuation
    act.calls.clear()
    scene.set_state(scene.initial_state)
    scene.reset()
    assert [c[0] for c in act.calls] == ["reset", "reset"]


def test_a_bad_command_is_refused_before_the_actuation_sees_it():
    scene = spd_sim.build_scene(SCENE, 0, config=SceneConfig(actuation=RecordingActuation))
    scene.actuation.calls.clear()
    with pytest.raises(InvalidInputError, match="NaN or inf"):
        scene.step(np.full(joints.NUM_JOINTS, np.nan))
    with pytest.raises(InvalidInputError, match="shape"):
        scene.step(np.zeros(6))
    assert scene.actuation.calls == []


def test_scene_config_keeps_actuation_none_by_default():
    assert SceneConfig().actuation is None
    assert dataclasses.replace(SceneConfig(), actuation=RecordingActuation).actuation is RecordingActuation


def test_actuation_name_is_servo_for_none_else_the_factorys_name():
    import functools

    def zero_torques(scene):
        return RecordingActuation(scene)

    assert spd_sim.actuation_name(None) == spd_sim.SERVO_ACTUATION == "servo"
    assert spd_sim.actuation_name(RecordingActuation) == "RecordingActuation"  # a class (spd-hw's follower)
    assert spd_sim.actuation_name(zero_torques) == "zero_torques"
    assert spd_sim.actuation_name(functools.partial(RecordingActuation)) == "partial"  # no __name__: its type
