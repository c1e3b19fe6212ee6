"""Differential IK iterations on mink tasks, with joint-position and joint-velocity limits as a box on dq.

Both QP paths solve the same problem as `mink.solve_ik` with `ConfigurationLimit(gain)` and
`VelocityLimit(v_max)`:

    min_dq  sum_i |W_i (J_i dq + e_i)|^2 + mu |dq|^2
    s.t.    max(gain (q_min - q), -v_max dt) <= dq <= min(gain (q_max - q), v_max dt)

* `"mink"`: a plain mink loop, `mink.solve_ik(..., solver)` through qpsolvers with the limits as dense
  inequality rows `G dq <= h`. The reference, and the path for any solver qpsolvers has installed.
* `"lean"` (default): the same tasks' weighted residuals (`Task.compute_qp_residual`, mink's native SE3
  code), the limits written directly as simple bounds, one `daqp.solve` call. Python overhead per
  iteration drops from ~90 us to ~25 us on the 2-core dev box; `tests/test_diff_ik.py` checks that both
  paths return the same dq to 1e-8.

Only hinge and slide joints are supported (nq == nv, q_min/q_max additive), which covers the arm and hand
models used here; a free or ball joint raises.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Literal

import mink
import mujoco
import numpy as np
import qpsolvers

from spd_retarget._errors import InvalidInputError, SolverError, check_choice

QpPath = Literal["lean", "mink"]
QP_PATHS: tuple[str, ...] = ("lean", "mink")


def installed_qp_solvers() -> tuple[str, ...]:
    """The QP solvers qpsolvers (hence mink) can use in this environment."""
    return tuple(qpsolvers.available_solvers)


@dataclasses.dataclass(frozen=True)
class BoxLimits:
    """Per-dof limits, all (nv,): positions [rad], speeds [rad/s]; `position_gain` as mink's ConfigurationLimit.

    With hinge/slide joints only, dof i is joint i, so `model.jnt_range[:, 0]` / `[:, 1]` are the position bounds.
    """

    q_lower_rad: np.ndarray
    q_upper_rad: np.ndarray
    v_max_rad_s: np.ndarray
    position_gain: float = 0.95


class DiffIK:
    """Iterates differential IK on one `mink.Configuration`; see the module docstring for the QP."""

    def __init__(
        self,
        configuration: mink.Configuration,
        tasks: Sequence[mink.Task],
        limits: BoxLimits,
        qp_path: str = "lean",
        solver: str = "daqp",
        damping: float = 1e-12,
        posture_cost: float = 0.0,
        posture_q_rad: np.ndarray | None = None,
    ):
        """`posture_cost`/`posture_q_rad` (nq,): a posture task (as `mink.PostureTask(cost)`), written into the
        lean QP directly (H += c^2 I, f += c^2 (q - q*)) and passed to mink as a PostureTask on the mink path."""
        check_choice("QP path", qp_path, QP_PATHS)
        model = configuration.model
        if model.nq != model.nv or np.any(
            (model.jnt_type == mujoco.mjtJoint.mjJNT_FREE) | (model.jnt_type == mujoco.mjtJoint.mjJNT_BALL)
        ):
            raise InvalidInputError("DiffIK supports hinge and slide joints only (nq == nv)")
        if qp_path == "lean":
            if "daqp" not in qpsolvers.available_solvers:
                raise SolverError("qp_path 'lean' needs the daqp package (pip install daqp)")
            if solver != "daqp":
                raise SolverError(
                    f"qp_path 'lean' always uses daqp; got solver {solver!r} (use qp_path='mink')"
                )
        else:
            check_choice("QP solver (installed)", solver, installed_qp_solvers())
        for name in ("q_lower_rad", "q_upper_rad", "v_max_rad_s"):
            if np.shape(getattr(limits, name)) != (model.nv,):
                raise InvalidInputError(f"BoxLimits.{name} must have shape ({model.nv},)")
        self.configuration = configuration
        self.tasks = list(tasks)
        self.posture_cost = float(posture_cost)
        self.posture_q_rad = (
            np.zeros(model.nq)
            if posture_q_rad is None
            else np.asarray(posture_q_rad, dtype=np.float64).copy()
        )
        if self.posture_q_rad.shape != (model.nq,):
            raise InvalidInputError(
                f"posture_q_rad must have shape ({model.nq},), got {self.posture_q_rad.shape}"
            )
        if qp_path == "mink" and self.posture_cost > 0.0:
            posture = mink.PostureTask(model, cost=self.posture_cost)
            posture.set_target(self.posture_q_rad)
            self.tasks.append(posture)
        self.limits = limits
        self.qp_path = qp_path
        self.solver = solver
        self.damping = damping
        self._lo = np.asarray(limits.q_lower_rad, dtype=np.float64)
        self._hi = np.asarray(limits.q_upper_rad, dtype=np.float64)
        self._vmax = np.asarray(limits.v_max_rad_s, dtype=np.float64)
        self._A = np.zeros((0, model.nv))
        self._diag = np.arange(model.nv) * (model.nv + 1)
        if qp_path == "mink":
            self._mink_limits = self._mink_limits_of(model)

    def _mink_limits_of(self, model: mujoco.MjModel) -> list[mink.Limit]:
        # A model-wide ConfigurationLimit uses the model's ranges; check they match ours.
        limited = model.jnt_limited.astype(bool)
        if not (
            np.allclose(model.jnt_range[limited, 0], self._lo[limited])
            and np.allclose(model.jnt_range[limited, 1], self._hi[limited])
        ):
            raise InvalidInputError(
                "qp_path 'mink' needs BoxLimits positions equal to the model's joint ranges"
            )
        velocities = {model.joint(j).name: float(self._vmax[model.jnt_dofadr[j]]) for j in range(model.njnt)}
        return [
            mink.ConfigurationLimit(model, gain=self.limits.position_gain),
            mink.VelocityLimit(model, velocities),
        ]

    def velocity(self, dt_s: float) -> np.ndarray:
        """Tangent velocity (nv,) [rad/s] for one step of `dt_s` [s] from the configuration's current q."""
        conf = self.configuration
        if self.qp_path == "mink":
            try:
                return mink.solve_ik(
                    conf, self.tasks, dt_s, self.solver, damping=self.damping, limits=self._mink_limits
                )
            except mink.NoSolutionFound as e:
                raise SolverError(f"QP solver {self.solver!r} found no solution: {e}") from e
        import daqp

        q = conf.data.qpos
        c2 = self.posture_cost * self.posture_cost
        if len(self.tasks) == 1:
            W, w_err, mu = self.tasks[0].compute_qp_residual(conf)
            H = W.T @ W
            f = -(w_err @ W)
        else:
            jacobians = []
            errors = []
            mu = 0.0
            for task in self.tasks:
                w_jac, w_e, task_mu = task.compute_qp_residual(conf)
                jacobians.append(w_jac)
                errors.append(w_e)
                mu += task_mu
            W = np.vstack(jacobians)
            H = W.T @ W
            f = -(np.concatenate(errors) @ W)
        H.flat[self._diag] += mu + self.damping + c2
        if c2 > 0.0:
            f += c2 * (q - self.posture_q_rad)
        gain = self.limits.position_gain
        step = self._vmax * dt_s
        upper = np.minimum(gain * (self._hi - q), step)
        lower = np.maximum(gain * (self._lo - q), -step)
        lower = np.minimum(lower, upper)  # a joint a hair outside its range: keep the box non-empty
        dq, _, exitflag, _ = daqp.solve(H, f, self._A, upper, lower)
        if exitflag < 1:
            raise SolverError(f"daqp returned exit flag {exitflag} (< 1: no solution)")
        return np.asarray(dq) / dt_s

    def iterate(self, iterations: int, dt_tick_s: float) -> None:
        """Run `iterations` steps of `dt_tick_s / iterations` each; the velocity limit then bounds the tick."""
        dt = dt_tick_s / iterations
        conf = self.configuration
        for _ in range(iterations):
            v = self.velocity(dt)
            if self.qp_path == "lean":
                conf.data.qpos += v * dt  # hinge/slide: mj_integratePos is addition
                conf.update()
            else:
                conf.integrate_inplace(v, dt)
