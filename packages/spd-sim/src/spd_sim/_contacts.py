"""Contact queries: which hand touches which object right now, and which bodies touch a body.

    touching = hand_object_contacts(scene)   # {"left": {"mug_0"}, "right": set()}

Used to refuse checkpoints while a hand holds something and to cut contact-free spans out of episodes, and by
the progress rubrics (`spd_sim._progress_rubrics`). A hand is the subtree of its palm body (`spd_sim.PALM_BODIES`):
palm and all finger links; the arm links are not part of it. An object is a `SceneObject` of the scene (its
body and every body below it). Only active contacts count: those MuJoCo turned into constraints
(`MjContact.exclude == 0`) at a distance at most `max_distance_m` (0: touching or penetrating).

Sleeping: with MuJoCo's island sleeping on (`PhysicsOptions.sleep`), resting objects stop colliding with
each other and with static furniture, so `touching_bodies` / `touching_geoms` see nothing between two
sleeping or static bodies. Hand contacts are unaffected: the robot's trees never sleep (they are actuated)
and wake whatever they touch.

Vectorised: per-geom lookup tables are built once per scene (`ContactIndex`) and each query indexes them
with the (ncon, 2) geom pairs of `MjData.contact`; no Python loop over contacts.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from spd_sim import joints
from spd_sim._errors import UnknownNameError
from spd_sim._robot import PALM_BODIES
from spd_sim._scene import Scene

NO_SIDE = -1
NO_OBJECT = -1


@dataclasses.dataclass(frozen=True)
class ContactIndex:
    """Per-geom tables of one compiled scene. Shapes: (ngeom,) int arrays."""

    geom_side: np.ndarray
    """Index into `joints.SIDES` of the hand a geom belongs to, or NO_SIDE."""
    geom_object: np.ndarray
    """Index into `object_names` of the scene object a geom belongs to, or NO_OBJECT."""
    object_names: tuple[str, ...]

    @classmethod
    def from_scene(cls, scene: Scene) -> ContactIndex:
        m = scene.model
        geom_body = m.geom_bodyid
        body_side = np.full(m.nbody, NO_SIDE, dtype=np.int64)
        for s, side in enumerate(joints.SIDES):
            palm = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, PALM_BODIES[side])
            body_side[_subtree(m, palm)] = s
        body_object = np.full(m.nbody, NO_OBJECT, dtype=np.int64)
        names = tuple(o.body for o in scene.objects)
        for i, body in enumerate(scene.object_body_ids):
            body_object[_subtree(m, int(body))] = i
        return cls(geom_side=body_side[geom_body], geom_object=body_object[geom_body], object_names=names)


def _subtree(model: mujoco.MjModel, root: int) -> np.ndarray:
    """Body ids of `root` and all its descendants (parents precede children in MuJoCo's body order)."""
    inside = np.zeros(model.nbody, dtype=bool)
    inside[root] = True
    for b in range(root + 1, model.nbody):
        inside[b] = inside[model.body_parentid[b]]
    return np.flatnonzero(inside)


def contact_index(scene: Scene) -> ContactIndex:
    """The scene's `ContactIndex`, built on first use and kept on the scene."""
    index = scene.__dict__.get("_contact_index")
    if index is None:
        index = ContactIndex.from_scene(scene)
        scene.__dict__["_contact_index"] = index
    return index


def active_contact_geoms(scene: Scene, max_distance_m: float = 0.0) -> np.ndarray:
    """(n, 2) geom ids of the active contacts now (see module docstring)."""
    d = scene.data
    if d.ncon == 0:
        return np.zeros((0, 2), dtype=np.int64)
    c = d.contact
    keep = (c.exclude == 0) & (c.dist <= max_distance_m)
    return np.asarray(c.geom[keep], dtype=np.int64)


def hand_object_contacts(scene: Scene, max_distance_m: float = 0.0) -> dict[str, set[str]]:
    """For each side ("left", "right"), the names of the scene objects (bodies) its hand touches now."""
    index = contact_index(scene)
    pairs = active_contact_geoms(scene, max_distance_m)
    out: dict[str, set[str]] = {side: set() for side in joints.SIDES}
    if len(pairs) == 0:
        return out
    side = index.geom_side[pairs]  # (n, 2)
    obj = index.geom_object[pairs]
    # A pair counts when one geom is a hand's and the other an object's, in either order.
    for a, b in ((0, 1), (1, 0)):
        hit = (side[:, a] != NO_SIDE) & (obj[:, b] != NO_OBJECT)
        for s, o in set(zip(side[hit, a].tolist(), obj[hit, b].tolist(), strict=True)):
            out[joints.SIDES[s]].add(index.object_names[o])
    return out


def hands_touching(scene: Scene, body: str, max_distance_m: float = 0.0) -> set[str]:
    """The sides whose hand touches the scene object `body` now."""
    if body not in contact_index(scene).object_names:
        raise UnknownNameError("object", body, contact_index(scene).object_names)
    return {side for side, bodies in hand_object_contacts(scene, max_distance_m).items() if body in bodies}


def _partner_geoms(scene: Scene, body: str, max_distance_m: float) -> np.ndarray:
    """Geom ids on the other side of every active contact that involves body `body`."""
    m = scene.model
    body_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body)
    if body_id < 0:
        raise UnknownNameError("body", body, [m.body(i).name for i in range(m.nbody)])
    pairs = active_contact_geoms(scene, max_distance_m)
    if len(pairs) == 0:
        return np.zeros(0, dtype=np.int64)
    bodies = m.geom_bodyid[pairs]
    return np.unique(np.concatenate([pairs[bodies[:, 0] == body_id, 1], pairs[bodies[:, 1] == body_id, 0]]))


def touching_bodies(scene: Scene, body: str, max_distance_m: float = 0.0) -> set[str]:
    """Names of the bodies in contact with body `body` (world-attached geoms, e.g. the table, give "world")."""
    m = scene.model
    return {
        m.body(int(b)).name for b in np.unique(m.geom_bodyid[_partner_geoms(scene, body, max_distance_m)])
    }


def touching_geoms(scene: Scene, body: str, max_distance_m: float = 0.0) -> set[str]:
    """Names of the geoms (of other bodies) in contact with body `body` now; unnamed geoms are left out."""
    m = scene.model
    return {name for g in _partner_geoms(scene, body, max_distance_m) if (name := m.geom(int(g)).name)}
