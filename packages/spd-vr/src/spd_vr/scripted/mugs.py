"""Mugs: lift a mug by its handle, hand it over, hang it.

An operator script (see `spd_vr.scripted.operator`): a generator yielding once per 60 Hz tick. It looks at
the scene (object poses from the sim), chooses with its own randomness (`op.rng`, from the episode seed) and
moves its hands; only wrist poses and hand keypoints leave it, through the retargeter.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from spd_vr.scripted.operator import Operator, hand_shape, rot_axis, rot_z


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
