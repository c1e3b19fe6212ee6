import mink
import numpy as np
import pytest

from spd_retarget import SolverError, UnknownChoiceError
from spd_retarget._diff_ik import BoxLimits, DiffIK
from spd_retarget._fingertip_task import FingertipPositionsTask
from spd_retarget._hand_model import fingertip_site_names, kinematic_hand_model
from spd_retarget._wrist_ik import arm_submodel


def _problem(model, q, qp_path, tasks_fn):
    conf = mink.Configuration(model)
    conf.update(q)
    tasks = tasks_fn(model)
    box = BoxLimits(model.jnt_range[:, 0].copy(), model.jnt_range[:, 1].copy(), np.full(model.nv, 2.0))
    return DiffIK(
        conf, tasks, box, qp_path=qp_path, posture_cost=1e-2, posture_q_rad=model.jnt_range.mean(axis=1)
    )


def _arm_tasks(model):
    task = mink.FrameTask(
        "right_wrist_site", "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3
    )
    task.set_target(
        mink.SE3.from_rotation_and_translation(
            mink.SO3.from_rpy_radians(0.3, -0.2, 0.1), np.array([0.3, -0.2, 0.3])
        )
    )
    return [task]


def _hand_tasks(model):
    task = FingertipPositionsTask(model, fingertip_site_names("right"), lm_damping=1e-2)
    task.set_target(
        np.array(
            [
                [0.05, 0.05, 0.1],
                [0.03, 0.03, 0.17],
                [0.03, 0.01, 0.17],
                [0.03, -0.01, 0.16],
                [0.04, -0.03, 0.15],
            ]
        )
    )
    return [task]


@pytest.mark.parametrize("which", ["arm", "hand"])
def test_lean_path_solves_the_same_qp_as_mink_solve_ik(which):
    model = arm_submodel("right") if which == "arm" else kinematic_hand_model("right")
    tasks_fn = _arm_tasks if which == "arm" else _hand_tasks
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])
        v_lean = _problem(model, q, "lean", tasks_fn).velocity(1 / 240)
        v_mink = _problem(model, q, "mink", tasks_fn).velocity(1 / 240)
        assert np.allclose(v_lean, v_mink, atol=1e-6, rtol=1e-6), np.abs(v_lean - v_mink).max()


def test_unknown_qp_path_and_solver_list_the_valid_choices():
    model = arm_submodel("right")
    conf = mink.Configuration(model)
    box = BoxLimits(model.jnt_range[:, 0].copy(), model.jnt_range[:, 1].copy(), np.ones(model.nv))
    with pytest.raises(UnknownChoiceError, match="lean"):
        DiffIK(conf, _arm_tasks(model), box, qp_path="fast")
    with pytest.raises(UnknownChoiceError, match="daqp"):
        DiffIK(conf, _arm_tasks(model), box, qp_path="mink", solver="no-such-solver")
    with pytest.raises(SolverError, match="daqp"):
        DiffIK(conf, _arm_tasks(model), box, qp_path="lean", solver="osqp")
