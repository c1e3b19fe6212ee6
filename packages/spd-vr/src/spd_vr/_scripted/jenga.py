"""Jenga: push a middle block of the tower out (rubric stage 1).

An operator script (see `spd_vr._scripted.operator`): a generator yielding once per 60 Hz tick. It looks at
the scene (object poses from the sim), chooses with its own randomness (`op.rng`, from the episode seed) and
moves its hands; only wrist poses and hand keypoints leave it, through the retargeter.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from spd_vr._scripted.operator import Operator, hand_shape, rot_axis, rot_z


def jenga_push(op: Operator) -> Iterator[None]:
    """Push a middle block of the tower out with the index finger of a pointing hand (rubric stage 1).

    Like a player: feel for loose blocks (the bricks of the even middle layers, whose long axis runs away from
    the robot, carrying the least load from above), push one slowly with the index fingertip while watching
    the bricks above it; if they start to move along, back off and try the next candidate (at most 2); stop
    once the brick is ~2 cm out, and retract.
    """
    from spd_sim.assets import jenga

    rng = op.rng
    candidates = [
        layer * jenga.BRICKS_PER_LAYER + i for layer in range(6, jenga.N_LAYERS - 2, 2) for i in range(3)
    ]
    loads = brick_loads_n(op, candidates)
    order = [candidates[i] for i in np.argsort(loads)]
    first = int(rng.integers(0, 2))  # some variety in which loose brick comes first
    order = [order[first]] + [b for k, b in enumerate(order) if k != first]
    side = "right" if rng.random() < 0.5 else "left"
    point = hand_shape(side, rest=1.0, index=0.0, thumb=0.9)
    speed = float(rng.uniform(0.8, 1.2))
    yield from op.move(side, 0.6 * speed, shape=point)  # (the tower is settled: loads were read above)
    yield from op.wait(0.3)
    op.set_point(side, op.point_offset(side, op.fingertip(side, "index")))
    op.servo[side] = True
    for attempt, b in enumerate(order[:2]):
        brick = f"brick_{b:02d}"
        layer = b // jenga.BRICKS_PER_LAYER
        p_brick, R_brick = op.body_pose(brick)
        axis = R_brick[:, 0].copy()
        axis[2] = 0.0
        axis /= np.linalg.norm(axis)
        if axis[0] < 0:
            axis = -axis  # push away from the robot
        yaw = float(np.arctan2(axis[1], axis[0]))
        # Tip pitched up: the finger behind the tip slopes down onto the crosswise layer below instead of
        # dragging the lightly loaded layer above along; the tip aims 2 mm below the brick's centre line.
        pitch = float(rng.uniform(0.15, 0.25))
        R = rot_axis(np.cross([0.0, 0.0, 1.0], axis), -pitch) @ rot_z(yaw) @ op.home[side].R_world
        near_end = p_brick - axis * (jenga.BRICK_SIZE_M[0] / 2) - np.array([0.0, 0.0, 0.002])
        above = near_end - 0.06 * axis + np.array([0.0, 0.0, 0.05])
        yield from op.move(side, (1.2 if attempt == 0 else 0.8) * speed, p_world_m=above, R_world=R)
        yield from op.move(side, 0.7 * speed, p_world_m=near_end - 0.04 * axis)
        yield from op.wait(0.3)
        watched = [f"brick_{i:02d}" for i in range((layer + 1) * 3, (layer + 2) * 3)]
        watched += [f"brick_{i:02d}" for i in range((jenga.N_LAYERS - 1) * 3, jenga.N_LAYERS * 3)]
        start = {w: op.body_pose(w)[0] for w in watched}
        p0 = op.body_pose(brick)[0]
        outcome = "short"
        for _ in op.move(side, 2.0 * speed, p_world_m=near_end + 0.035 * axis):
            yield
            # The tower leans ~1 cm under the push (soft contacts); 1.8 cm means it is dragged along.
            if max(np.linalg.norm(op.body_pose(w)[0] - start[w]) for w in watched) > 0.018:
                outcome = "tower moves"
                break
            if float(np.dot(op.body_pose(brick)[0] - p0, axis)) > 0.02:
                outcome = "out"
                break
        # Back off along the brick's axis, out of the tower, whatever happened.
        tip_now = op.target[side].p_world_m.copy()
        yield from op.move(side, 0.6 * speed, p_world_m=tip_now - 0.05 * axis)
        if outcome == "out":
            break
    yield from op.move(side, 0.8 * speed, p_world_m=op.target[side].p_world_m + np.array([0.0, 0.0, 0.04]))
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
