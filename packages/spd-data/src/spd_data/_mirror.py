"""Mirroring a sim robot state through the left/right symmetry plane (world y -> -y), and measuring it.

The joint map itself lives in `spd_sim.joints` (`mirror_joints`, `MIRROR_PERM`, `MIRROR_SIGN`); this module
applies it to MuJoCo states of the robot and checks the physical claim behind the symmetry augmentation:
a mirrored command trajectory, stepped from the mirrored state, produces the mirrored motion.

`mirror_replay_error` steps a trajectory and its mirror image side by side and returns the largest distance
between each body's position and the reflection of its partner's. The YAM arm chain is not exactly
mirror-symmetric (its link frames and inertias are one-handed), so the error is not zero; the measured
figure is in README.md and its bound in tests/test_mirror.py.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import mujoco
import numpy as np

from spd_sim.joints import mirror_joints

REFLECT_Y = np.array([1.0, -1.0, 1.0])


def mirrored_body_pairs(model: mujoco.MjModel) -> list[tuple[int, int]]:
    """(body, partner) ids for every `left_*` body with a `right_*` partner, and vice versa."""
    pairs = []
    for b in range(model.nbody):
        name = model.body(b).name
        for a, z in (("left_", "right_"), ("right_", "left_")):
            if name.startswith(a):
                partner = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, z + name[len(a) :])
                if partner >= 0:
                    pairs.append((b, partner))
    return pairs


def mirror_robot_qpos(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """A copy of `qpos` (nq,) with the 56 robot joints mirrored (other joints unchanged)."""
    from spd_sim import joint_qpos_adr

    adr = joint_qpos_adr(model)
    out = np.array(qpos, dtype=np.float64)
    out[adr] = mirror_joints(out[adr])
    return out


@dataclasses.dataclass(frozen=True)
class MirrorReplayError:
    max_body_error_m: float
    """Largest |p_body(original) - reflect(p_partner(mirrored))| over ticks and bodies [m]."""
    max_static_error_m: float
    """The same at tick 0 (kinematic asymmetry of the model alone, before any dynamics) [m]."""
    max_joint_error_rad: float
    """Largest |q(mirrored run) - mirror_joints(q(original run))| over ticks [rad]."""


def mirror_replay_error(
    model: mujoco.MjModel,
    q0_rad: np.ndarray,
    commands_rad: np.ndarray,
    substeps: int = 8,
    mirror_fn: Callable[[np.ndarray], np.ndarray] = mirror_joints,
) -> MirrorReplayError:
    """Step `commands_rad` (N, 56) from `q0_rad` (56,) and the mirrored ones (`mirror_fn`) from the mirrored
    start, and compare the runs' body positions through the reflection y -> -y."""
    from spd_sim import joint_qpos_adr

    adr = joint_qpos_adr(model)
    pairs = np.array(mirrored_body_pairs(model))
    runs = []
    for mirror in (False, True):
        d = mujoco.MjData(model)
        d.qpos[adr] = mirror_fn(q0_rad) if mirror else q0_rad
        d.ctrl[:56] = d.qpos[adr]
        mujoco.mj_forward(model, d)
        xs, qs = [d.xpos.copy()], [d.qpos[adr].copy()]
        for c in commands_rad:
            d.ctrl[:56] = mirror_fn(c) if mirror else c
            for _ in range(substeps):
                mujoco.mj_step(model, d)
            xs.append(d.xpos.copy())
            qs.append(d.qpos[adr].copy())
        runs.append((np.array(xs), np.array(qs)))
    (x_a, q_a), (x_b, q_b) = runs
    err = np.linalg.norm(x_a[:, pairs[:, 0]] - x_b[:, pairs[:, 1]] * REFLECT_Y, axis=-1)
    return MirrorReplayError(float(err.max()), float(err[0].max()), float(np.abs(q_b - mirror_fn(q_a)).max()))
