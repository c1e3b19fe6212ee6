"""Progress rubrics of the five evaluation tasks, computed from sim state: `(score, max_score)`.

    rubric = make_rubric(task.rubric, scene)   # right after reset: it records the initial state
    for tick in episode:
        scene.step(command)
        rubric.update(scene)                   # once per 60 Hz control tick
    rubric.score, rubric.max_score

A rubric is a stateful object because some stages need history (a plate was lifted, a mug was handed over).
Stages are ordered: a stage counts only once the stages before it have been reached, so teleporting an
object into its goal scores nothing. Stages that describe an end state (racked, hung, in the bin, placed on
top) are re-evaluated every tick and can be lost again; stages that describe an event (lifted, handed over,
pushed out) are latched. World frame as in `spd_sim._scene` (table top z = 0).

The registry is the literal dict `RUBRICS` (name -> class); `Task.rubric` names one.
"""

from __future__ import annotations

import abc

import mujoco
import numpy as np

from spd_sim import joints
from spd_sim._assets import bottles, cups, dishes, jenga, mugs
from spd_sim._contacts import hand_object_contacts
from spd_sim._errors import InvalidInputError, UnknownNameError
from spd_sim._scene import Scene

LIFT_HEIGHT_M = 0.05
"""An object counts as lifted once its centre of mass rose this far above where it started."""


def _body_id(scene: Scene, name: str) -> int:
    i = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_BODY, name)
    if i < 0:
        raise UnknownNameError("body", name, [o.body for o in scene.objects])
    return i


def _bodies_of_kind(scene: Scene, prefix: str) -> list[str]:
    names = [o.body for o in scene.objects if o.free and o.body.startswith(prefix)]
    if not names:
        raise UnknownNameError("object", f"{prefix}*", [o.body for o in scene.objects])
    return names


def _in_frame(scene: Scene, body_id: int, point_world_m: np.ndarray) -> np.ndarray:
    """`point_world_m` in the frame of body `body_id`."""
    d = scene.data
    return d.xmat[body_id].reshape(3, 3).T @ (np.asarray(point_world_m) - d.xpos[body_id])


def _drawn_word(scene: Scene, rubric: str) -> str:
    """The word the task drew (`spelling/word` in the task sample); ValueError when it drew none."""
    word = scene.sample.values.get("spelling/word") if scene.sample is not None else None
    if word is None:
        raise InvalidInputError(
            f"the {rubric} rubric needs a task that draws a word (spelling_blocks_spelling)"
        )
    return str(word)


class Rubric(abc.ABC):
    """Base: `update(scene)` once per control tick, then read `score` (int) and `max_score` (int)."""

    name: str = ""
    max_score: int = 0
    stages: tuple[str, ...] = ()
    """Stage names in order (stage i is reached when the score is >= i); `stage_names()` pads them."""

    def __init__(self, scene: Scene):
        self.score = 0

    @abc.abstractmethod
    def update(self, scene: Scene) -> int:
        """Advance the rubric by one control tick; returns the score."""

    @property
    def progress(self) -> tuple[int, int]:
        return self.score, self.max_score

    def stage_names(self) -> tuple[str, ...]:
        """One name per score step 1..max_score (named `stages` first, then "stage i")."""
        named = tuple(self.stages[: self.max_score])
        return named + tuple(f"stage {i}" for i in range(len(named) + 1, self.max_score + 1))


class BottlesInBin(Rubric):
    """+1 per bottle whose centre of mass is inside the bin (within its walls, below the rim); max 4."""

    name = "bottles_in_bin"
    stages = ("1 bottle in bin", "2 bottles", "3 bottles", "4 bottles")

    def __init__(self, scene: Scene):
        super().__init__(scene)
        self.bottles = [_body_id(scene, b) for b in _bodies_of_kind(scene, "bottle_")]
        self.max_score = min(4, len(self.bottles))
        self.bin = _body_id(scene, bottles.BIN_NAME)
        m = scene.model
        floor = m.geom(f"{bottles.BIN_NAME}_floor")
        wall = m.geom(f"{bottles.BIN_NAME}_wall_x+")
        self.inner_half_xy_m = np.array(floor.size[:2]) - bottles.BIN_WALL_M
        self.floor_top_m = float(floor.size[2] * 2)
        self.rim_m = float(wall.size[2] * 2)

    def inside(self, scene: Scene) -> np.ndarray:
        """(n_bottles,) bool: which bottles are in the bin now."""
        p = np.array([_in_frame(scene, self.bin, scene.data.xipos[b]) for b in self.bottles])
        return (
            np.all(np.abs(p[:, :2]) < self.inner_half_xy_m, axis=1)
            & (p[:, 2] > self.floor_top_m)
            & (p[:, 2] < self.rim_m)
        )

    def update(self, scene: Scene) -> int:
        self.score = int(min(self.max_score, self.inside(scene).sum()))
        return self.score


class _PlateRubric(Rubric):
    """What the dishes rubrics share: the plates, the rack, and each plate's latched lift (its centre of mass
    `LIFT_HEIGHT_M` above its start); max 2 per plate."""

    def __init__(self, scene: Scene):
        super().__init__(scene)
        self.plates = _bodies_of_kind(scene, "plate_")
        self.ids = [_body_id(scene, p) for p in self.plates]
        self.max_score = 2 * len(self.plates)
        self.rack = _body_id(scene, dishes.RACK_NAME)
        self.start_z_m = np.array([scene.data.xipos[i, 2] for i in self.ids])
        self.lifted = np.zeros(len(self.plates), dtype=bool)
        floor = scene.model.geom(f"{dishes.RACK_NAME}_floor")
        self.rack_half_xy_m = np.array(floor.size[:2])

    def update_lifted(self, scene: Scene) -> np.ndarray:
        """Latch and return (n_plates,) bool: lifted at some tick so far."""
        z = np.array([scene.data.xipos[i, 2] for i in self.ids])
        self.lifted |= z > self.start_z_m + LIFT_HEIGHT_M
        return self.lifted


class PlateRacking(_PlateRubric):
    """Per plate: +1 once lifted (latched), then +1 while it stands in the rack, released; max 2 per plate."""

    name = "plate_racking"

    def racked(self, scene: Scene) -> np.ndarray:
        """(n_plates,) bool: standing (normal within 30 degrees of horizontal) between the rack's pin rows,
        resting low in it, touched by no hand."""
        held = set().union(*hand_object_contacts(scene).values())
        out = np.zeros(len(self.plates), dtype=bool)
        for k, (name, i) in enumerate(zip(self.plates, self.ids, strict=True)):
            normal_z = scene.data.xmat[i].reshape(3, 3)[2, 2]
            p = _in_frame(scene, self.rack, scene.data.xipos[i])
            within = abs(p[0]) < self.rack_half_xy_m[0] and abs(p[1]) < self.rack_half_xy_m[1]
            low = p[2] < dishes.RACK_BASE_HEIGHT_M + dishes.PLATE_RADIUS_RANGE_M[1] + 0.02
            out[k] = abs(normal_z) < 0.5 and within and low and name not in held
        return out

    def update(self, scene: Scene) -> int:
        lifted = self.update_lifted(scene)
        self.score = int(lifted.sum() + (lifted & self.racked(scene)).sum())
        return self.score


NEST_XY_M = 0.02
"""Cup j is nested over cup k while their axes are closer than this horizontally and j sits above k by less
than `NEST_DZ_LEVELS` pyramid levels (`CupStacking`)."""
NEST_DZ_LEVELS = 0.6
LEVEL_Z_TOL_M = 0.012
"""A mouth-down cup is on pyramid level i while its origin is within this of level i's height."""


class CupStacking(Rubric):
    """The paper's cup stacking score: the destacking moves plus six correct cups; max 8 (two nests of 3).

    Destacking (latched, one point per starting nest of two or more cups): the nest counts as destacked
    once no cup of it is nested over another cup of it (`NEST_XY_M`, `NEST_DZ_LEVELS`): all its cups taken
    apart. Correct cups (now, re-evaluated every tick), one point each:
      bottom row (at most 3): mouth down on the table (`LEVEL_Z_TOL_M`), no cup nested over it;
      middle row (at most 2): mouth down one level up, resting on two counted bottom cups;
      top (1): mouth down two levels up, resting on the two counted middle cups.
    An upper cup counts only on counted supports, so the rows fill in order; the destacking points and the
    cup points add (a cup taken off the first nest may be placed before the second nest is touched), so
    stage i is "score >= i". Departure from the earlier rubric (6 cups + "all six" + "released"): the paper
    gives the two extra points to the destacking moves, not to completion and release.
    """

    name = "cup_stacking"
    rows: tuple[int, int, int] = (3, 2, 1)
    """Most cups counted per level (bottom, middle, top): the pyramid of six."""
    exclusive_supports = False
    """Whether a counted cup may support only one upper cup (separate small pyramids)."""
    complete = "pyramid, nests apart"
    """What the last stage's name calls the finished state."""

    def __init__(self, scene: Scene):
        super().__init__(scene)
        self.cups = _bodies_of_kind(scene, "cup_")
        self.ids = [_body_id(scene, c) for c in self.cups]
        # All cups of a set are identical: read the dimensions back from the compiled model.
        m = scene.model
        lip = m.geom(f"{self.cups[0]}_lip_00")
        self.level_height_m = float(lip.pos[2] + cups.LIP_RADIUS_M)
        """Height of one pyramid level: a mouth-down cup's origin above its support."""
        lip_radius = float(np.linalg.norm(lip.pos[:2]))
        bottom_radius = float(m.geom(f"{self.cups[0]}_bottom").size[0])
        self.support_dist_m = (0.5 * lip_radius, lip_radius + 0.8 * bottom_radius)
        """Horizontal distance from an upper cup to each of its two supports for its lip to rest on their
        bottoms (nominally about one lip radius)."""
        self.nests = self._starting_nests(scene)
        """Cup indices of each starting nest of two or more cups (from the state at construction)."""
        self.destacked = np.zeros(len(self.nests), dtype=bool)
        self.n_correct_cups = min(sum(self.rows), len(self.cups))
        self.max_score = self.n_correct_cups + len(self.nests)
        self.stages = tuple(
            f"{i} of {self.max_score}" + (f" ({self.complete})" if i == self.max_score else "")
            for i in range(1, self.max_score + 1)
        )

    def nested_over(self, scene: Scene) -> np.ndarray:
        """(n, n) bool: [k, j] is True while cup j is nested over cup k now."""
        pos = np.array([scene.data.xpos[i] for i in self.ids])
        dist = np.linalg.norm(pos[:, None, :2] - pos[None, :, :2], axis=2)
        dz = pos[:, 2][None, :] - pos[:, 2][:, None]  # dz[k, j]: how far cup j is above cup k
        return (dist < NEST_XY_M) & (dz > 0) & (dz < NEST_DZ_LEVELS * self.level_height_m)

    def _starting_nests(self, scene: Scene) -> list[list[int]]:
        over = self.nested_over(scene)
        linked = over | over.T
        groups: list[list[int]] = []
        seen: set[int] = set()
        for k in range(len(self.ids)):
            if k in seen:
                continue
            group, todo = [], [k]
            while todo:
                j = todo.pop()
                if j in seen:
                    continue
                seen.add(j)
                group.append(j)
                todo.extend(int(x) for x in np.flatnonzero(linked[j]))
            if len(group) >= 2:
                groups.append(sorted(group))
        return groups

    def placement(self, scene: Scene) -> tuple[int, int, int]:
        """Counted cups per level (bottom, middle, top) now."""
        d = scene.data
        pos = np.array([d.xpos[i] for i in self.ids])
        inverted = np.array([d.xmat[i].reshape(3, 3)[2, 2] < -0.9 for i in self.ids])
        h = self.level_height_m
        level = np.full(len(self.ids), -1)
        for k in range(len(self.ids)):
            if inverted[k]:
                lv = int(np.round(pos[k, 2] / h)) - 1
                if 0 <= lv <= 2 and abs(pos[k, 2] - (lv + 1) * h) < LEVEL_Z_TOL_M:
                    level[k] = lv
        dist = np.linalg.norm(pos[:, None, :2] - pos[None, :, :2], axis=2)
        over = self.nested_over(scene)
        bottom = [k for k in range(len(self.ids)) if level[k] == 0 and not over[k].any()]

        def supported(candidates: list[int], supports: list[int], most: int) -> list[int]:
            lo, hi = self.support_dist_m
            free, out = list(supports), []
            for k in candidates:
                under = [s for s in free if lo < dist[k, s] < hi]
                if len(under) >= 2 and len(out) < most:
                    out.append(k)
                    if self.exclusive_supports:
                        free = [s for s in free if s not in under[:2]]
            return out

        middle = supported([k for k in range(len(self.ids)) if level[k] == 1], bottom, self.rows[1])
        top = supported([k for k in range(len(self.ids)) if level[k] == 2], middle, self.rows[2])
        return min(self.rows[0], len(bottom)), len(middle), len(top)

    def update(self, scene: Scene) -> int:
        over = self.nested_over(scene)
        for n, nest in enumerate(self.nests):
            self.destacked[n] |= not over[np.ix_(nest, nest)].any()
        b, mid, t = self.placement(scene)
        self.score = int(self.destacked.sum()) + min(self.n_correct_cups, b + mid + t)
        return self.score


class CupPyramidsOfThree(CupStacking):
    """Two small pyramids from two nests of three (two cups mouth down side by side, one on them): the
    destacking moves plus six correct cups; max 8.

    As `CupStacking`, with other rows: bottom cups count up to four, middle cups (one level up, each on two
    counted bottom cups that carry no other middle cup) up to two, none on top."""

    name = "cup_pyramids_of_three"
    rows = (4, 2, 0)
    exclusive_supports = True
    complete = "two pyramids, nests apart"


class JengaExtract(Rubric):
    """Push a block out of the middle of the tower, pull it free without collapse, place it on top; max 3.

    Middle block: any brick below the top two layers and above the bottom one. Stages:
    1. pushed (latched): it moved `PUSH_M` along its long axis out of its slot;
    2. pulled free (latched, after 1): its centre is more than a brick length from its slot;
    3. on top (now, after 2): it rests above the top layer, within the tower's footprint, released.
    The tower must stand for any stage to count: every other brick (but the top layer, which may shift while
    the block is placed on it) within `COLLAPSE_M` of where it started, horizontally and vertically (a
    settled tower sinks ~0.8 mm per layer into its soft contacts, ~14 mm at the top).
    """

    name = "jenga"
    max_score = 3
    stages = ("pushed out", "pulled free", "on top")
    PUSH_M = 0.015
    COLLAPSE_M = 0.03

    def __init__(self, scene: Scene):
        super().__init__(scene)
        self.bricks = _bodies_of_kind(scene, "brick_")
        if len(self.bricks) != jenga.N_BRICKS:
            raise InvalidInputError(
                f"the jenga rubric needs the {jenga.N_BRICKS}-brick tower, got {len(self.bricks)}"
            )
        self.ids = np.array([_body_id(scene, b) for b in self.bricks])
        d = scene.data
        self.start_pos_m = d.xpos[self.ids].copy()
        self.start_axis = np.array([d.xmat[i].reshape(3, 3)[:, 0] for i in self.ids])
        self.layer = np.arange(len(self.ids)) // jenga.BRICKS_PER_LAYER
        self.middle = (self.layer >= 1) & (self.layer <= jenga.N_LAYERS - 3)
        self.center_xy_m = self.start_pos_m[:, :2].mean(axis=0)
        self.top_layer = np.flatnonzero(self.layer == jenga.N_LAYERS - 1)
        self.block: int | None = None
        self.pushed = False
        self.pulled = False

    def top_z_m(self, scene: Scene) -> float:
        """Height of the top layer's highest brick centre now."""
        return float(scene.data.xpos[self.ids[self.top_layer], 2].max())

    def collapsed(self, scene: Scene, moved: int | None) -> bool:
        delta = scene.data.xpos[self.ids] - self.start_pos_m
        disp = np.maximum(np.linalg.norm(delta[:, :2], axis=1), np.abs(delta[:, 2]))
        others = np.ones(len(self.ids), dtype=bool)
        others[self.layer == jenga.N_LAYERS - 1] = False
        if moved is not None:
            others[moved] = False
        return bool(np.any(disp[others] > self.COLLAPSE_M))

    def update(self, scene: Scene) -> int:
        d = scene.data
        delta = d.xpos[self.ids] - self.start_pos_m
        along = np.abs(np.einsum("ij,ij->i", delta, self.start_axis))
        if self.block is None:
            candidates = np.flatnonzero(self.middle & (along > self.PUSH_M))
            if len(candidates) == 1 and not self.collapsed(scene, int(candidates[0])):
                self.block = int(candidates[0])
                self.pushed = True
        if self.block is None:
            self.score = 0
            return 0
        k = self.block
        standing = not self.collapsed(scene, k)
        if self.pushed and not self.pulled and standing:
            self.pulled = bool(np.linalg.norm(delta[k, :2]) > jenga.BRICK_SIZE_M[0])
        on_top = False
        if self.pulled and standing:
            pos = d.xpos[self.ids[k]]
            held = set().union(*hand_object_contacts(scene).values())
            on_top = (
                pos[2] > self.top_z_m(scene) + 0.5 * jenga.BRICK_SIZE_M[2]
                and np.linalg.norm(pos[:2] - self.center_xy_m) < 0.04
                and self.bricks[k] not in held
                and np.linalg.norm(d.cvel[self.ids[k]]) < 0.1
            )
        self.score = int(self.pushed) + int(self.pulled) + int(on_top)
        return self.score


class MugHanging(Rubric):
    """Lift a mug, hand it over to the other hand, hang it on a hook of the mug tree; max 3.

    1. lifted (latched): its centre of mass `LIFT_HEIGHT_M` above the start while a hand touches it; the
       hand that then holds it alone is the giver;
    2. handed over (latched, after 1): still lifted and held by the other hand alone;
    3. hung (now, after 2): a hook passes through the handle's opening, no hand touches the mug, and it is
       still lifted. Checked geometrically (hook centreline against the handle loop), not through contacts,
       because MuJoCo does not collide a sleeping mug with the static tree.
    With several mugs the best mug's stages count.
    """

    name = "mug_hanging"
    max_score = 3
    stages = ("lifted", "handed over", "hung")

    def __init__(self, scene: Scene):
        super().__init__(scene)
        self.mugs = _bodies_of_kind(scene, "mug_")
        self.ids = [_body_id(scene, b) for b in self.mugs]
        self.start_z_m = np.array([scene.data.xipos[i, 2] for i in self.ids])
        self.giver: list[str | None] = [None] * len(self.mugs)
        self.lifted = [False] * len(self.mugs)
        self.handed_over = [False] * len(self.mugs)
        m = scene.model
        tree = _body_id(scene, mugs.TREE_NAME)
        self.tree = tree
        self.hooks_tree_m = [mugs.hook_segment_m(yaw, height) for yaw, height in mugs.HOOKS]
        self.handle_loops_m = [self._handle_loop(m, name) for name in self.mugs]

    @staticmethod
    def _handle_loop(m: mujoco.MjModel, mug: str) -> tuple[np.ndarray, float]:
        """The handle's centreline as (n, 2) points (x, z) in the mug frame, and the mug's outer radius."""
        points = []
        k = 0
        while mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{mug}_handle_{k}") >= 0:
            g = m.geom(f"{mug}_handle_{k}")
            axis = np.zeros(9)
            mujoco.mju_quat2Mat(axis, g.quat)
            half = axis.reshape(3, 3)[:, 2] * g.size[1]
            points += [g.pos - half, g.pos + half]
            k += 1
        pts = np.array(points)[:, [0, 2]]
        return pts, float(m.geom(f"{mug}_bottom").size[0])

    def hook_through_handle(self, scene: Scene, k: int) -> bool:
        """Whether a hook's centreline crosses the mug's handle plane (mug y = 0) inside the handle loop."""
        d = scene.data
        R_wt, p_wt = d.xmat[self.tree].reshape(3, 3), d.xpos[self.tree]
        loop, radius = self.handle_loops_m[k]
        for root, tip in self.hooks_tree_m:
            a = _in_frame(scene, self.ids[k], p_wt + R_wt @ root)
            b = _in_frame(scene, self.ids[k], p_wt + R_wt @ tip)
            if (a[1] > 0) == (b[1] > 0):
                continue
            c = a + (b - a) * (a[1] / (a[1] - b[1]))  # where the hook pierces y = 0
            if radius < c[0] < loop[:, 0].max() and loop[:, 1].min() < c[2] < loop[:, 1].max():
                return True
        return False

    def update(self, scene: Scene) -> int:
        hands = hand_object_contacts(scene)
        best = 0
        for k, (name, i) in enumerate(zip(self.mugs, self.ids, strict=True)):
            holding = {side for side in joints.SIDES if name in hands[side]}
            high = scene.data.xipos[i, 2] > self.start_z_m[k] + LIFT_HEIGHT_M
            if not self.lifted[k] and holding and high:
                self.lifted[k] = True
            if self.lifted[k] and self.giver[k] is None and len(holding) == 1:
                self.giver[k] = next(iter(holding))
            if self.giver[k] is not None and not self.handed_over[k] and high and len(holding) == 1:
                self.handed_over[k] = next(iter(holding)) != self.giver[k]
            hung = self.handed_over[k] and not holding and high and self.hook_through_handle(scene, k)
            best = max(best, int(self.lifted[k]) + int(self.handed_over[k]) + int(hung))
        self.score = best
        return best


class SpellingFirstLetter(Rubric):
    """The first step of spelling the drawn word: slide its first letter onto the mark; max 2.

    1. moved (latched): the block came 3 cm closer to the mark while a hand touched it;
    2. placed (end state, after 1): its centre within `PLACE_TOL_M` of the mark, released (a cube rests on
       any face).
    The mark is `MARK_XY_M` (world frame), in front of the robot between the hands, where the word starts.
    """

    name = "spelling_first_letter"
    max_score = 2
    stages = ("first letter moved", "first letter on the mark")
    MARK_XY_M = np.array([0.34, 0.0])
    PLACE_TOL_M = 0.04

    def __init__(self, scene: Scene):
        super().__init__(scene)
        self.word = _drawn_word(scene, self.name)
        first = next(o for o in scene.objects if o.kind == f"block_{self.word[0]}")
        self.body = first.body
        self.id = _body_id(scene, first.body)
        self.start_dist_m = float(np.linalg.norm(scene.data.xipos[self.id, :2] - self.MARK_XY_M))
        self.moved = False

    def update(self, scene: Scene) -> int:
        held = set().union(*hand_object_contacts(scene).values())
        dist = float(np.linalg.norm(scene.data.xipos[self.id, :2] - self.MARK_XY_M))
        if not self.moved and self.body in held and dist < self.start_dist_m - 0.03:
            self.moved = True
        placed = self.moved and self.body not in held and dist < self.PLACE_TOL_M
        self.score = int(self.moved) + int(placed)
        return self.score


class SpellingWord(Rubric):
    """The whole drawn word in a row, left to right as seen from the robot; max = the word's length.

    Letter i counts when a block of that letter, touched by a hand at some tick since reset (latched, so a
    block that happens to start on a slot does not count), lies with its centre within `PLACE_TOL_M` of
    slot i and no hand touches it (end state), and only while letters 0..i-1 count (in order; each block
    fills one slot, so a doubled letter needs two blocks). Any block of the right letter fills a slot (two
    E blocks are interchangeable). Slot i is `SpellingFirstLetter.MARK_XY_M + i * spacing * ROW_DIR_XY`
    (world frame): the robot stands at -x looking along +x, so its left-to-right is world +y to -y. The
    spacing is the largest edge among the word's blocks (`<body>/edge_m` in the sample) plus `GAP_M`, so
    neighbours fit side by side with a gap the hand need not hit.
    """

    name = "spelling_word"
    stages = (
        "1 letter placed",
        "2 letters placed",
        "3 letters placed",
        "4 letters placed",
        "5 letters placed",
    )
    MARK_XY_M = SpellingFirstLetter.MARK_XY_M
    ROW_DIR_XY = np.array([0.0, -1.0])
    GAP_M = 0.02
    PLACE_TOL_M = 0.04

    def __init__(self, scene: Scene):
        super().__init__(scene)
        self.word = _drawn_word(scene, self.name)
        self.max_score = len(self.word)
        self.candidates = [[o.body for o in scene.objects if o.kind == f"block_{c}"] for c in self.word]
        # The scene builds the word's letters first, in order: block_00, block_01, ...
        word_blocks = [f"block_{i:02d}" for i in range(len(self.word))]
        self.spacing_m = max(float(scene.sample.values[f"{b}/edge_m"]) for b in word_blocks) + self.GAP_M
        self.slots_xy_m = [
            self.MARK_XY_M + i * self.spacing_m * self.ROW_DIR_XY for i in range(len(self.word))
        ]
        self.ids = {b: _body_id(scene, b) for bodies in self.candidates for b in bodies}
        self.touched: set[str] = set()

    def update(self, scene: Scene) -> int:
        held = set().union(*hand_object_contacts(scene).values())
        self.touched |= held & set(self.ids)
        used: set[str] = set()
        score = 0
        for bodies, slot in zip(self.candidates, self.slots_xy_m, strict=True):
            free = [b for b in bodies if b in self.touched and b not in held and b not in used]
            dists = [float(np.linalg.norm(scene.data.xipos[self.ids[b], :2] - slot)) for b in free]
            if not dists or min(dists) >= self.PLACE_TOL_M:
                break
            used.add(free[int(np.argmin(dists))])
            score += 1
        self.score = score
        return score


class BrickRelay(Rubric):
    """Slide a loose brick across the table from one hand to the other; max 3 (the best brick's stages).

    A brick's giver is the hand on the side of the midline (world y = 0; the robot's left is +y) where the
    brick starts, its taker the other hand. Stages, in order:
    1. given (latched): the brick came `GIVE_M` closer to the taker's side than it started while the giver
       touched it;
    2. taken over (latched, after 1): the taker touches it, the giver does not;
    3. delivered (end state, after 2): its centre lies more than `DELIVER_M` past the midline on the taker's
       side and no hand touches it.
    """

    name = "brick_relay"
    max_score = 3
    stages = ("given (pushed towards the other hand)", "taken over by the other hand", "delivered")
    GIVE_M = 0.03
    DELIVER_M = 0.10

    def __init__(self, scene: Scene):
        super().__init__(scene)
        self.bricks = _bodies_of_kind(scene, "brick_")
        self.ids = np.array([_body_id(scene, b) for b in self.bricks])
        start_y = scene.data.xipos[self.ids, 1].copy()
        self.toward = np.where(start_y > 0.0, -1.0, 1.0)
        """(n,) sign of world y on each brick's taker side."""
        self.start_along_m = start_y * self.toward
        self.giver = ["left" if y > 0.0 else "right" for y in start_y]
        self.taker = [joints.SIDES[1 - joints.SIDES.index(g)] for g in self.giver]
        self.given = np.zeros(len(self.ids), dtype=bool)
        self.taken = np.zeros(len(self.ids), dtype=bool)

    def update(self, scene: Scene) -> int:
        hands = hand_object_contacts(scene)
        along = scene.data.xipos[self.ids, 1] * self.toward
        best = 0
        for k, name in enumerate(self.bricks):
            by_giver = name in hands[self.giver[k]]
            by_taker = name in hands[self.taker[k]]
            if not self.given[k] and by_giver and along[k] > self.start_along_m[k] + self.GIVE_M:
                self.given[k] = True
            if self.given[k] and not self.taken[k] and by_taker and not by_giver:
                self.taken[k] = True
            delivered = self.taken[k] and not (by_giver or by_taker) and along[k] > self.DELIVER_M
            best = max(best, int(self.given[k]) + int(self.taken[k]) + int(delivered))
        self.score = best
        return best


class VowelConsonantSort(Rubric):
    """Sort the letter blocks by colour class: vowels to the robot's left, consonants to its right; max 2.

    A block is on its side while its centre lies more than `SIDE_MARGIN_M` past the midline (world y = 0)
    on its class's side (vowels +y, consonants -y) and no hand touches it. Stages (end states, re-evaluated
    every tick, in order):
    1. vowels left: every vowel on its side;
    2. all sorted: every block on its side.
    Nothing counts before a hand has touched a block (latched), so an operator who does nothing scores
    nothing on a seed whose blocks happen to start sorted.
    """

    name = "sort_vowels_consonants"
    max_score = 2
    stages = ("vowels left", "all sorted")
    SIDE_MARGIN_M = 0.03

    def __init__(self, scene: Scene):
        from spd_sim._assets import blocks

        super().__init__(scene)
        self.blocks = _bodies_of_kind(scene, "block_")
        kinds = {o.body: o.kind for o in scene.objects}
        self.vowel = np.array([kinds[b].removeprefix("block_") in blocks.VOWELS for b in self.blocks])
        self.side_sign = np.where(self.vowel, 1.0, -1.0)
        """(n,) sign of world y on each block's side."""
        self.ids = np.array([_body_id(scene, b) for b in self.blocks])
        self.touched = False

    def on_side(self, scene: Scene) -> np.ndarray:
        """(n_blocks,) bool: which blocks lie on their side now, untouched."""
        held = set().union(*hand_object_contacts(scene).values())
        free = np.array([b not in held for b in self.blocks])
        return free & (scene.data.xipos[self.ids, 1] * self.side_sign > self.SIDE_MARGIN_M)

    def update(self, scene: Scene) -> int:
        held = set().union(*hand_object_contacts(scene).values())
        self.touched |= bool(held & set(self.blocks))
        ok = self.on_side(scene)
        vowels_left = self.touched and bool(ok[self.vowel].all())
        self.score = int(vowels_left) + int(vowels_left and bool(ok.all()))
        return self.score


UPRIGHT_COS = 0.95
"""An object stands upright while its body z axis is within ~18 degrees of world z (cosine above this)."""
ON_TABLE_Z_M = 0.01
"""... and on the table while its body origin (the underside centre of a mug or bottle) is below this."""


def _stands_on_table(scene: Scene, body_id: int) -> bool:
    """Whether body `body_id` (origin at its underside centre) stands upright on the table top now."""
    d = scene.data
    return bool(d.xmat[body_id, 8] > UPRIGHT_COS and abs(d.xpos[body_id, 2]) < ON_TABLE_Z_M)


class MugAcross(Rubric):
    """Move the mug to the other side of the table and set it down upright; max 2.

    The mug's start side is the side of the midline (world y = 0; the robot's left is +y) its underside
    centre starts on (y = 0 counts as left). Stages, in order:
    1. lifted (latched): its centre of mass `LIFT_HEIGHT_M` above the start while a hand touches it;
    2. across (end state, after 1): it stands upright on the table (`UPRIGHT_COS`, `ON_TABLE_Z_M`), no hand
       touches it, and its underside centre lies more than `ACROSS_M` past the midline on the other side.
    With several mugs the best mug's stages count.
    """

    name = "mug_across"
    max_score = 2
    stages = ("lifted", "set down upright on the other side")
    ACROSS_M = 0.05

    def __init__(self, scene: Scene):
        super().__init__(scene)
        self.mugs = _bodies_of_kind(scene, "mug_")
        self.ids = np.array([_body_id(scene, b) for b in self.mugs])
        d = scene.data
        self.start_z_m = d.xipos[self.ids, 2].copy()
        self.toward = np.where(d.xpos[self.ids, 1] >= 0.0, -1.0, 1.0)
        """(n,) sign of world y on each mug's other side."""
        self.lifted = np.zeros(len(self.ids), dtype=bool)

    def update(self, scene: Scene) -> int:
        held = set().union(*hand_object_contacts(scene).values())
        d = scene.data
        best = 0
        for k, (name, i) in enumerate(zip(self.mugs, self.ids, strict=True)):
            if not self.lifted[k] and name in held and d.xipos[i, 2] > self.start_z_m[k] + LIFT_HEIGHT_M:
                self.lifted[k] = True
            across = (
                self.lifted[k]
                and name not in held
                and _stands_on_table(scene, i)
                and d.xpos[i, 1] * self.toward[k] > self.ACROSS_M
            )
            best = max(best, int(self.lifted[k]) + int(across))
        self.score = best
        return best


class BottleOnMark(Rubric):
    """Stand a bottle on the round mark on the table (the bottles scene's `mark` option); max 2.

    1. lifted (latched): a bottle's centre of mass `LIFT_HEIGHT_M` above its start while a hand touches it;
    2. on the mark (end state, after 1): that bottle stands upright on the table (`UPRIGHT_COS`,
       `ON_TABLE_Z_M`), no hand touches it, and its underside centre lies within `PLACE_TOL_M` of the mark's
       centre (horizontally).
    The best bottle's stages count.
    """

    name = "bottle_on_mark"
    max_score = 2
    stages = ("lifted", "standing on the mark")
    PLACE_TOL_M = 0.03

    def __init__(self, scene: Scene):
        super().__init__(scene)
        self.bottles = _bodies_of_kind(scene, "bottle_")
        self.ids = np.array([_body_id(scene, b) for b in self.bottles])
        if bottles.MARK_NAME not in [o.body for o in scene.objects]:
            raise InvalidInputError(
                f"the {self.name} rubric needs the bottles scene with a mark (layout option mark=True)"
            )
        self.mark_xy_m = scene.data.xpos[_body_id(scene, bottles.MARK_NAME), :2].copy()
        self.start_z_m = scene.data.xipos[self.ids, 2].copy()
        self.lifted = np.zeros(len(self.ids), dtype=bool)

    def update(self, scene: Scene) -> int:
        held = set().union(*hand_object_contacts(scene).values())
        d = scene.data
        best = 0
        for k, (name, i) in enumerate(zip(self.bottles, self.ids, strict=True)):
            if not self.lifted[k] and name in held and d.xipos[i, 2] > self.start_z_m[k] + LIFT_HEIGHT_M:
                self.lifted[k] = True
            on_mark = (
                self.lifted[k]
                and name not in held
                and _stands_on_table(scene, i)
                and float(np.linalg.norm(d.xpos[i, :2] - self.mark_xy_m)) < self.PLACE_TOL_M
            )
            best = max(best, int(self.lifted[k]) + int(on_mark))
        self.score = best
        return best


PLATE_FLAT_COS = 0.9
"""A plate lies flat while its normal is within ~26 degrees of vertical (either face up) ..."""
PLATE_ON_TABLE_Z_M = 0.03
"""... with its centre of mass below this (on the table, not on the other plate or the rack)."""


class PlatePlacing(_PlateRubric):
    """Take the plates out of the dish rack and lay them flat on the table, one in front of each hand; max 2
    per plate.

    Per plate: +1 once lifted (latched: its centre of mass `LIFT_HEIGHT_M` above the start), then +1 while it
    lies flat on the table (`PLATE_FLAT_COS`, `PLATE_ON_TABLE_Z_M`), off the rack's floor, released, in front
    of a hand: on one side of the midline (world y = 0; +y is the robot's left). At most one laid plate counts
    per side, so two plates laid on one side score one "laid" point.
    """

    name = "plate_placing"

    def laid(self, scene: Scene) -> np.ndarray:
        """(n_plates,) bool: lying flat on the table off the rack, touched by no hand."""
        held = set().union(*hand_object_contacts(scene).values())
        d = scene.data
        out = np.zeros(len(self.plates), dtype=bool)
        for k, (name, i) in enumerate(zip(self.plates, self.ids, strict=True)):
            p = _in_frame(scene, self.rack, d.xipos[i])
            on_rack = abs(p[0]) < self.rack_half_xy_m[0] and abs(p[1]) < self.rack_half_xy_m[1]
            flat = abs(d.xmat[i, 8]) > PLATE_FLAT_COS and d.xipos[i, 2] < PLATE_ON_TABLE_Z_M
            out[k] = flat and not on_rack and name not in held
        return out

    def update(self, scene: Scene) -> int:
        laid = self.update_lifted(scene) & self.laid(scene)
        sides = {bool(scene.data.xipos[i, 1] >= 0.0) for i, ok in zip(self.ids, laid, strict=True) if ok}
        self.score = int(self.lifted.sum()) + len(sides)
        return self.score


RUBRICS: dict[str, type[Rubric]] = {
    "bottle_on_mark": BottleOnMark,
    "bottles_in_bin": BottlesInBin,
    "brick_relay": BrickRelay,
    "cup_pyramids_of_three": CupPyramidsOfThree,
    "cup_stacking": CupStacking,
    "jenga": JengaExtract,
    "mug_across": MugAcross,
    "mug_hanging": MugHanging,
    "plate_placing": PlatePlacing,
    "plate_racking": PlateRacking,
    "sort_vowels_consonants": VowelConsonantSort,
    "spelling_first_letter": SpellingFirstLetter,
    "spelling_word": SpellingWord,
}


def make_rubric(name: str, scene: Scene) -> Rubric:
    """The rubric `name` for `scene`, which must be at its initial state (the rubric records it)."""
    try:
        cls = RUBRICS[name]
    except KeyError:
        raise UnknownNameError("rubric", name, RUBRICS) from None
    return cls(scene)
