"""Operator scripts per task (see `scripted_operator`): generators yielding once per 60 Hz tick.

Each script plays a human operator: it looks at the scene (object poses from the sim), chooses what to do
with its own randomness (`op.rng`, seeded from the episode seed), and moves its hands; only wrist poses and
hand keypoints leave it, through the retargeter.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from spd_apps.scripted_operator import Operator, hand_shape, rot_axis, rot_z

# ---------------------------------------------------------------------------------------------- Jenga


def jenga_push(op: Operator) -> Iterator[None]:
    """Push a middle block of the tower out with the index finger of a pointing hand (rubric stage 1).

    Chooses a layer whose bricks run along the push direction (even layers, long axis ~ +x), the centre
    brick of it, and the hand; approaches 5 cm in front of the brick's near end at its height, pushes
    3-4 cm along the brick's axis, and backs off.
    """
    from spd_sim.assets import jenga

    rng = op.rng
    # Like a player who feels for a loose block: the bricks carrying the least load from above (bricks differ
    # by +-0.4 mm, so in each layer one or two carry the layer above), among the even middle layers.
    candidates = [
        layer * jenga.BRICKS_PER_LAYER + i for layer in range(6, jenga.N_LAYERS - 2, 2) for i in range(3)
    ]
    loads = brick_loads_n(op, candidates)
    loosest = [candidates[i] for i in np.argsort(loads)[:3]]
    brick = f"brick_{int(rng.choice(loosest)):02d}"
    p_brick, R_brick = op.body_pose(brick)
    axis = R_brick[:, 0].copy()
    axis[2] = 0.0
    axis /= np.linalg.norm(axis)
    if axis[0] < 0:
        axis = -axis  # push away from the robot
    side = "right" if rng.random() < 0.5 else "left"
    point = hand_shape(side, rest=1.0, index=0.0, thumb=0.9)
    yaw = float(np.arctan2(axis[1], axis[0]))
    # Tip pitched up: the finger behind the tip slopes down onto the (heavily loaded, crosswise) layer below
    # instead of dragging the lightly loaded layer above along.
    pitch = float(rng.uniform(0.15, 0.25))
    R = rot_axis(np.cross([0.0, 0.0, 1.0], axis), -pitch) @ rot_z(yaw) @ op.home[side].R_world
    near_end = p_brick - axis * (jenga.BRICK_SIZE_M[0] / 2)
    push_m = float(rng.uniform(0.022, 0.03))
    speed = float(rng.uniform(0.8, 1.2))
    # Form the pointing hand, then servo the index fingertip.
    yield from op.move(side, 0.6 * speed, shape=point)  # (the tower is settled: loads were read above)
    yield from op.wait(0.3)
    op.set_point(side, op.point_offset(side, op.fingertip(side, "index")))
    op.servo[side] = True
    above = near_end - 0.06 * axis + np.array([0.0, 0.0, 0.05])
    yield from op.move(side, 1.2 * speed, p_world_m=above, R_world=R)
    yield from op.move(side, 0.7 * speed, p_world_m=near_end - 0.04 * axis)
    yield from op.wait(0.4)
    yield from op.move(side, 1.6 * speed, p_world_m=near_end + push_m * axis)
    yield from op.wait(0.3)
    yield from op.move(side, 0.8 * speed, p_world_m=near_end - 0.06 * axis)
    op.servo[side] = False
    yield from op.wait(0.3)


def brick_loads_n(op: Operator, bricks: list[int]) -> np.ndarray:
    """Normal force [N] each brick feels from bricks resting on it (what a player feels as tightness)."""
    import mujoco

    m, d = op.scene.model, op.scene.data
    body = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"brick_{b:02d}"): k for k, b in enumerate(bricks)}
    loads = np.zeros(len(bricks))
    force = np.zeros(6)
    for c in range(d.ncon):
        con = d.contact[c]
        b1, b2 = m.geom_bodyid[con.geom1], m.geom_bodyid[con.geom2]
        for lower, upper in ((b1, b2), (b2, b1)):
            if lower in body and d.xpos[upper, 2] > d.xpos[lower, 2] + 0.005:
                mujoco.mj_contactForce(m, d, c, force)
                loads[body[lower]] += abs(force[0])
    return loads


SCRIPTS = {
    "jenga_tower_extract": jenga_push,
}
"""Task name -> operator script (literal registry)."""
