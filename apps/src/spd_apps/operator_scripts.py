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


# -------------------------------------------------------------------------------------------- Bottles


def _bottle_params(op: Operator, i: int) -> tuple[float, float]:
    """(radius, body height) [m] of bottle i, from the task sample (what the operator sees)."""
    v = op.scene.sample.values
    return float(v[f"bottle_{i}/radius_m"]), float(v[f"bottle_{i}/body_height_m"])


def bottles_toss(op: Operator) -> Iterator[None]:
    """Pick the outermost bottle by its neck from above, lift it over the bin and let go (1 bottle in bin).

    The hand on that bottle's side comes down palm first over the cap, fingers pointing away from the
    robot, and closes into a fist around the neck: the shoulder, wider than the neck, rests on the curled
    fingers, so the bottle hangs in the hand. Lift above the bin's rim, move over the bin centre, open.
    """
    from spd_sim.assets import bottles

    rng = op.rng
    names = [o.body for o in op.scene.objects if o.body.startswith("bottle_")]
    pos = np.array([op.body_pose(n)[0] for n in names])
    k = int(np.argmin(pos[:, 1])) if rng.random() < 0.5 else int(np.argmax(pos[:, 1]))
    side = "right" if pos[k, 1] <= np.median(pos[:, 1]) else "left"
    i = int(names[k].split("_")[1])
    v = op.scene.sample.values
    radius, height = _bottle_params(op, i)
    neck_r, neck_h = float(v[f"bottle_{i}/neck_radius_m"]), float(v[f"bottle_{i}/neck_height_m"])
    shoulder = (
        0.0
        if v[f"bottle_{i}/shape"] == "slim"
        else radius * (0.6 if v[f"bottle_{i}/shape"] != "square" else 0.3)
    )
    z_neck = height + shoulder + 0.5 * neck_h
    R = op.home[side].R_world
    op.set_point(side, np.array([neck_r + 0.03, 0.0, 0.07]))  # neck axis in the wrist frame
    op.servo[side] = True
    xy = pos[k, :2]
    open_hand = hand_shape(side, rest=0.0, thumb=0.3)
    grip = hand_shape(side, rest=1.0, thumb=1.0)
    speed = float(rng.uniform(0.9, 1.2))
    yield from op.move(side, 1.4 * speed, p_world_m=[*xy, z_neck + 0.08], R_world=R, shape=open_hand)
    yield from op.move(side, 0.9 * speed, p_world_m=[*xy, z_neck])
    yield from op.move(side, 0.7 * speed, shape=grip)
    yield from op.wait(0.3)
    bin_p, _ = op.body_pose(bottles.BIN_NAME)
    rim = float(v["bin/wall_height_m"])
    z_carry = rim + z_neck + 0.05
    yield from op.move(side, 1.0 * speed, p_world_m=[*xy, z_carry])
    yield from op.move(side, 1.2 * speed, p_world_m=[bin_p[0], bin_p[1], z_carry])
    yield from op.move(side, 0.4 * speed, shape=open_hand)
    yield from op.wait(0.6)
    yield from op.move(side, 0.8 * speed, p_world_m=op.target[side].p_world_m + np.array([-0.1, 0.0, 0.05]))
    op.servo[side] = False
    yield from op.wait(0.4)


# ------------------------------------------------------------------------------------------------ Mugs


def mug_lift(op: Operator) -> Iterator[None]:
    """Lift the mug by its handle on a pointing index finger (rubric stage 1 of 3; no hand-over yet).

    The hand on the handle's side, palm down, points its index finger along the normal of the handle's
    plane, tip pitched up so that a handle resting on the finger slides towards the knuckle, threads it
    through the handle's opening below the top bar, and lifts 10 cm: the top bar comes to rest on the finger.
    """
    rng = op.rng
    name = next(o.body for o in op.scene.objects if o.body.startswith("mug_"))
    i = int(name.split("_")[1])
    v = op.scene.sample.values
    p_mug, R_mug = op.body_pose(name)
    radius, height = float(v[f"mug_{i}/radius_m"]), float(v[f"mug_{i}/height_m"])
    reach = float(v[f"mug_{i}/handle_reach_m"])
    handle_dir = R_mug[:, 0].copy()
    handle_dir[2] = 0.0
    handle_dir /= np.linalg.norm(handle_dir)
    normal = np.cross([0.0, 0.0, 1.0], handle_dir)
    if normal[0] < 0:
        normal = -normal  # thread the finger away from the robot
    inside = p_mug + handle_dir * (radius + 0.5 * reach) + np.array([0.0, 0.0, 0.5 * height])
    side = "left" if inside[1] > 0 else "right"
    yaw = float(np.arctan2(normal[1], normal[0]))
    pitch = float(rng.uniform(0.25, 0.35))
    R = rot_axis(np.cross([0.0, 0.0, 1.0], normal), -pitch) @ rot_z(yaw) @ op.home[side].R_world
    point = hand_shape(side, rest=1.0, index=0.0, thumb=0.9)
    speed = float(rng.uniform(0.9, 1.2))
    yield from op.move(side, 0.6 * speed, shape=point)
    op.set_point(side, op.point_offset(side, op.fingertip(side, "index")))
    op.servo[side] = True
    start = inside - 0.07 * normal
    yield from op.move(side, 1.6 * speed, p_world_m=start + [0.0, 0.0, 0.05], R_world=R)
    yield from op.move(side, 0.7 * speed, p_world_m=start)
    yield from op.move(side, 1.0 * speed, p_world_m=inside + 0.035 * normal)
    yield from op.move(side, 1.5 * speed, p_world_m=op.target[side].p_world_m + [0.0, 0.0, 0.10])
    yield from op.wait(1.0)


# ---------------------------------------------------------------------------------------- Spelling blocks


def spelling_first_letter(op: Operator) -> Iterator[None]:
    """Slide the word's first letter onto the mark where the word starts, with the flat fingers.

    Finds the block of the word's first letter; holds the hand flat with the fingers pointing down and the
    finger pads facing the push direction (a 6 cm wide pusher, so the block cannot turn away as it does
    under one fingertip); sets the fingertips down behind the block (the side away from the mark) and pushes
    it along the straight line to the mark. Looks again: while the block is more than 2.5 cm off the mark,
    lifts, re-plans from where the block is and pushes again (at most 3 pushes); then lifts away.
    """
    from spd_apps.task_scores import SpellingFirstLetter

    rng = op.rng
    word = str(op.scene.sample.values["spelling/word"])
    block = next(o for o in op.scene.objects if o.kind == f"block_{word[0]}")
    edge = float(op.scene.sample.values[f"{block.body}/edge_m"])
    mark = SpellingFirstLetter.MARK_XY_M
    side = "left" if op.body_pose(block.body)[0][1] > 0 else "right"
    flat = hand_shape(side, rest=0.0, thumb=0.6)
    speed = float(rng.uniform(0.9, 1.2))
    yield from op.move(side, 0.5 * speed, shape=flat)
    op.set_point(side, op.point_offset(side, op.fingertip(side, "middle")))
    op.servo[side] = True
    tip_z = 0.012
    z_down = np.array([0.0, 0.0, -1.0])
    for attempt in range(3):
        p_block, _ = op.body_pose(block.body)
        d = mark - p_block[:2]
        dist = float(np.linalg.norm(d))
        if dist < 0.025:
            break
        u = np.array([*(d / dist), 0.0])
        R = np.stack([u, np.cross(z_down, u), z_down], axis=1)  # columns: volar = u, fingers down
        behind = np.array([*p_block[:2], tip_z]) - u * (edge / 2 + 0.025)
        yield from op.move(
            side,
            (1.5 if attempt == 0 else 1.0) * speed,
            p_world_m=behind + [0.0, 0.0, edge + 0.06],
            R_world=R,
        )
        yield from op.move(side, 0.8 * speed, p_world_m=behind)
        goal = np.array([*mark, tip_z]) - u * (edge / 2 + 0.012)
        yield from op.move(side, max(1.0, dist / 0.07) * speed, p_world_m=goal)
        yield from op.wait(0.2)
        yield from op.move(side, 0.6 * speed, p_world_m=goal - 0.03 * u + [0.0, 0.0, edge + 0.05])
    op.servo[side] = False
    yield from op.wait(0.4)


SCRIPTS = {
    "mugs_hang_mug": mug_lift,
    "spelling_blocks_spelling": spelling_first_letter,
    "bottles_toss_in_bin": bottles_toss,
    "jenga_tower_extract": jenga_push,
}
"""Task name -> operator script (literal registry)."""
