"""`PushOperator`: the stand-in headset of `spd bench vr`, whose right hand pushes one object of the scene.

Open loop (it streams a timed path, as the sim bench's push motion does); the path (world frame, the index
fingertip's targets, the wrist placed by the fingertip's offset at home; the left hand stays at home):
    0.0-0.5 s   both wrists at the robot's home wrist poses (the retargeter's clutch maps them onto the robot)
    0.5-1.5 s   to a point `APPROACH_BACK_M` behind and `APPROACH_UP_M` above the contact point, the wrist
                pitching `PITCH_RAD` fingers-down
    1.5-2.2 s   to the contact point (a side push: `LEAD_M` short of the object's near side; a press: just
                above the object's top)
    2.2-6.0 s   the push: `PUSH_DEPTH_M` past the near side along the push direction (a press sinks
                `PRESS_DEPTH_M` into the object's top and slides along)
The pushed object: a Jenga tower's middle brick of layer 8, along its length (the extraction move); otherwise
the free object nearest the objects' centroid, pushed away from the robot (+x). Objects taller than
`MIN_SIDE_PUSH_TOP_M` are pushed from the side at mid-height (at least `MIN_SIDE_PUSH_Z_M` above the table,
where the pitched hand clears it); flat ones (a loose Jenga brick, a lying block) are pressed from above
and slid: a fingertip aimed at their side, 7 mm above the table, never reached it (the hand meets the table
first), so those bench entries had measured hands near, not on, the bricks.
"""

from __future__ import annotations

import itertools

import mujoco
import numpy as np

from spd_sim import FINGERTIP_SITES, WRIST_SITES, push_target, tasks
from spd_vr._hand_stream import message_from_wrists_world
from spd_vr._messages import HandsMessage

PUSH_DEPTH_M = 0.035
"""The index fingertip goes this far past the pushed object's near side (a tower brick comes ~3 cm out)."""
LEAD_M = 0.02
"""A side push's contact waypoint: this far before the object's near side."""
APPROACH_BACK_M = 0.06
APPROACH_UP_M = 0.06
PRESS_DEPTH_M = 0.012
"""A press's fingertip target this far below the object's top (the object stops the finger: it presses)."""
MIN_SIDE_PUSH_Z_M = 0.04
"""Lowest fingertip height of a side push: below it the hand (pitched `PITCH_RAD`) meets the table."""
MIN_SIDE_PUSH_TOP_M = 0.05
"""Objects whose top is lower are pressed from above rather than pushed from the side."""
PITCH_RAD = 0.5
"""The pushing hand's wrist pitched this much fingers-down from its home orientation."""
PATH_TIMES_S = (0.5, 1.5, 2.2, 6.0)


class PushOperator:
    """Hand frames for one task's scene (same task and seed as the server's), see the module docstring.

    `message(seq, t_s)` is the frame to send at `t_s` [s] since the stream started."""

    def __init__(self, task: str, seed: int):
        from spd_vr._scripted.operator import hand_shape

        scene, _ = tasks.reset_task(task, seed)
        m, d = scene.model, scene.data
        self.home: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for side in ("left", "right"):
            site = m.site(WRIST_SITES[side]).id
            self.home[side] = (d.site_xpos[site].copy(), d.site_xmat[site].reshape(3, 3).copy())
        self.body, axis, _ = push_target(scene)
        depth = PUSH_DEPTH_M
        lo, hi = _world_aabb(m, d, self.body)
        centre = 0.5 * (lo + hi)
        half = float(np.abs(axis) @ (0.5 * (hi - lo)))
        near = centre - axis * half
        # The pushing hand: its home orientation pitched fingers-down about the horizontal axis normal to
        # the push (the wrist site's z runs along the fingers).
        pitch_axis = np.cross([0.0, 0.0, 1.0], axis)
        R_pitch = _rotation(pitch_axis, PITCH_RAD)
        self.R_push = R_pitch @ self.home["right"][1]
        tip_site = m.site(FINGERTIP_SITES["right"][1]).id
        R_home = self.home["right"][1]
        self.tip_in_wrist_m = R_home.T @ (d.site_xpos[tip_site] - self.home["right"][0])
        self.press = bool(hi[2] < MIN_SIDE_PUSH_TOP_M)
        if self.press:
            over = np.array([*(near + axis * min(half, 0.02))[:2], hi[2]])
            contact = over + [0.0, 0.0, 0.003]
            tips = [
                over - APPROACH_BACK_M * axis + [0.0, 0.0, APPROACH_UP_M],
                contact,
                over + depth * axis - [0.0, 0.0, PRESS_DEPTH_M],
            ]
        else:
            z = min(max(centre[2] - 0.002, MIN_SIDE_PUSH_Z_M), hi[2] - 0.005)
            near[2] = z
            tips = [
                near - APPROACH_BACK_M * axis + [0.0, 0.0, APPROACH_UP_M],
                near - LEAD_M * axis,
                near + depth * axis,
            ]
        home_tip = self.home["right"][0] + R_home @ self.tip_in_wrist_m
        self.tip_path_m = list(zip(PATH_TIMES_S, [home_tip, *tips], strict=True))
        """(time [s], index fingertip target (3,) [m] in the world) waypoints."""
        self.shapes = {
            "left": hand_shape("left", rest=0.0),
            "right": hand_shape("right", rest=1.0, index=0.0, thumb=0.9),
        }

    def tip_target_m(self, t_s: float) -> np.ndarray:
        """The fingertip's target at `t_s` on the path (minimum jerk between waypoints)."""
        path = self.tip_path_m
        if t_s <= path[0][0]:
            return path[0][1]
        for (t_a, p_a), (t_b, p_b) in itertools.pairwise(path):
            if t_s < t_b:
                a = (t_s - t_a) / (t_b - t_a)
                a = a**3 * (10 - 15 * a + 6 * a * a)
                return (1 - a) * p_a + a * p_b
        return path[-1][1]

    def message(self, seq: int, t_s: float) -> HandsMessage:
        target = self.tip_target_m(t_s)
        pitch = min(max((t_s - PATH_TIMES_S[0]) / (PATH_TIMES_S[1] - PATH_TIMES_S[0]), 0.0), 1.0)
        R = _interp_rotation(self.home["right"][1], self.R_push, pitch)
        wrist = target - R @ self.tip_in_wrist_m
        wrists = {"left": self.home["left"], "right": (wrist, R)}
        return message_from_wrists_world(seq, t_s, wrists, self.shapes)


def _world_aabb(m: mujoco.MjModel, d: mujoco.MjData, body: str) -> tuple[np.ndarray, np.ndarray]:
    """(lo (3,), hi (3,)) [m]: world axis-aligned box around the colliding geoms of `body` and its children."""
    root = m.body(body).id
    inside = np.zeros(m.nbody, dtype=bool)
    inside[root] = True
    for b in range(root + 1, m.nbody):
        inside[b] = inside[m.body_parentid[b]]
    geoms = [g for g in np.flatnonzero(inside[m.geom_bodyid]) if m.geom_contype[g] or m.geom_conaffinity[g]]
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for g in geoms:
        R = d.geom_xmat[g].reshape(3, 3)
        c = d.geom_xpos[g] + R @ m.geom_aabb[g, :3]
        h = np.abs(R) @ m.geom_aabb[g, 3:]
        lo, hi = np.minimum(lo, c - h), np.maximum(hi, c + h)
    return lo, hi


def _rotation(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """(3, 3) rotation by `angle_rad` about the unit `axis`."""
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis), angle_rad)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    return R.reshape(3, 3)


def _interp_rotation(R0: np.ndarray, R1: np.ndarray, s: float) -> np.ndarray:
    from spd_vr._scripted.operator import interp_rot

    return interp_rot(R0, R1, s)
