"""Bottles: pick a bottle and toss it into the bin.

An operator script (see `spd_vr.scripted.operator`): a generator yielding once per 60 Hz tick. It looks at
the scene (object poses from the sim), chooses with its own randomness (`op.rng`, from the episode seed) and
moves its hands; only wrist poses and hand keypoints leave it, through the retargeter.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from spd_vr.scripted.operator import Operator, hand_shape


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
