"""Spelling blocks: lettered cubes scattered on the table, or packed in a tray to unload.

Options (all optional):
    word: bool         draw a target word from `WORDS` (key `spelling/word`) and include its letters (default False)
    n_distractors: int extra random letters besides the word (default 2)
    n_blocks: int      without a word: this many blocks (default 8)
    n_vowels: int      without a word: this many of them vowels, the rest consonants (default n_blocks // 3)
    uniform_edge: bool one edge length for the whole set (pyramids need matching blocks; default False)
    layout: str        "scattered" (default) or "tray" (blocks packed in a fixed open tray)
Block bodies are `block_00`, `block_01`, ...; `SceneObject.kind` is `block_<letter>` (e.g. `block_A`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from spd_sim._assets import blocks
from spd_sim._sampling import Sampler
from spd_sim._scene import SceneObject
from spd_sim._scenes.placement import scatter_xy

LAYOUTS = ("scattered", "tray")
WORDS: tuple[str, ...] = (
    "CAT", "DOG", "SUN", "MAP", "BOX", "CUP", "HAT", "PEN", "RED", "BUS",
    "FISH", "FROG", "STAR", "TREE", "MILK", "BIRD", "CAKE", "LAMP", "SHIP", "ROBOT",
)  # fmt: skip
"""Target words of the spelling task: 3-5 letters, none longer than the table holds in one row."""
TRAY_NAME = "block_tray"
TRAY_WALL_HEIGHT_M = 0.035
TRAY_WALL_M = 0.008
TRAY_CELL_M = 0.058
"""Tray grid pitch: the largest block (50 mm) plus 8 mm of play."""
TRAY_GRID = (4, 3)
"""Cells along tray x and y; the tray holds up to 12 blocks in one layer."""


def _letters(sampler: Sampler, options: dict) -> list[str]:
    if options.get("word", False):
        word = sampler.choice("spelling/word", WORDS)
        n_extra = int(options.get("n_distractors", 2))
        extra = [sampler.choice(f"spelling/distractor_{i}", blocks.ALPHABET) for i in range(n_extra)]
        return [*word, *extra]
    n = int(options.get("n_blocks", 8))
    n_vowels = int(options.get("n_vowels", n // 3))
    if not 0 <= n_vowels <= n:
        raise ValueError(f"n_vowels must be within [0, n_blocks={n}], got {n_vowels}")
    vowels = sorted(blocks.VOWELS)
    consonants = [c for c in blocks.ALPHABET if c not in blocks.VOWELS]
    letters = [
        sampler.choice(f"spelling/letter_{i}", vowels if i < n_vowels else consonants) for i in range(n)
    ]
    order = sampler.permutation("spelling/letter_order", n)
    return [letters[i] for i in order]


def add_tray(spec: mujoco.MjSpec, center_xy_m: np.ndarray) -> mujoco.MjsBody:
    """A fixed open tray (floor + four walls) centred at `center_xy_m`, floor on the table.

    Its parts share one static body and never collide with each other or the table (contype 0); objects and
    the robot still hit them (conaffinity 1).
    """
    inner_x = TRAY_GRID[0] * TRAY_CELL_M
    inner_y = TRAY_GRID[1] * TRAY_CELL_M
    floor_m = 0.004
    body = spec.worldbody.add_body(name=TRAY_NAME, pos=[center_xy_m[0], center_xy_m[1], 0.0])
    style = dict(type=mujoco.mjtGeom.mjGEOM_BOX, rgba=[0.45, 0.30, 0.20, 1.0], contype=0, conaffinity=1)
    body.add_geom(
        name=f"{TRAY_NAME}_floor",
        size=[inner_x / 2, inner_y / 2, floor_m / 2],
        pos=[0, 0, floor_m / 2],
        **style,
    )
    h = TRAY_WALL_HEIGHT_M
    w = TRAY_WALL_M
    for sign in (-1, 1):
        body.add_geom(
            name=f"{TRAY_NAME}_wall_x{'+' if sign > 0 else '-'}",
            size=[w / 2, inner_y / 2 + w, h / 2],
            pos=[sign * (inner_x / 2 + w / 2), 0, h / 2],
            **style,
        )
        body.add_geom(
            name=f"{TRAY_NAME}_wall_y{'+' if sign > 0 else '-'}",
            size=[inner_x / 2, w / 2, h / 2],
            pos=[0, sign * (inner_y / 2 + w / 2), h / 2],
            **style,
        )
    return body


def build(spec: mujoco.MjSpec, sampler: Sampler, options: dict) -> list[SceneObject]:
    layout = options.get("layout", "scattered")
    if layout not in LAYOUTS:
        raise ValueError(f"unknown spelling_blocks layout {layout!r}; valid: {LAYOUTS}")
    letters = _letters(sampler, options)
    shared_edge = (
        sampler.uniform("spelling/edge_m", *blocks.EDGE_RANGE_M) if options.get("uniform_edge") else None
    )
    params = [blocks.sample_block(sampler, f"block_{i:02d}", c, shared_edge) for i, c in enumerate(letters)]
    if layout == "tray":
        if len(params) > TRAY_GRID[0] * TRAY_GRID[1]:
            raise ValueError(f"the tray holds {TRAY_GRID[0] * TRAY_GRID[1]} blocks, got {len(params)}")
        center = sampler.uniform_vec("spelling/tray_xy_m", [0.40, -0.06], [0.46, 0.06])
        add_tray(spec, center)
        cells = sampler.permutation("spelling/tray_cells", TRAY_GRID[0] * TRAY_GRID[1])
        xy = []
        for i in range(len(params)):
            gx, gy = cells[i] % TRAY_GRID[0], cells[i] // TRAY_GRID[0]
            local = np.array([(gx - (TRAY_GRID[0] - 1) / 2), (gy - (TRAY_GRID[1] - 1) / 2)]) * TRAY_CELL_M
            xy.append(center + local)
        z0 = 0.004
    else:
        xy = scatter_xy(sampler, "spelling/scatter", len(params), cell_m=0.08, footprint_m=0.072)
        z0 = 0.0
    objects = []
    for i, (p, pos_xy) in enumerate(zip(params, xy, strict=True)):
        name = f"block_{i:02d}"
        # In the tray blocks stay square to the walls (a yawed 50 mm cube would not fit a 58 mm cell).
        yaw = sampler.uniform(f"{name}/yaw_rad", -0.6, 0.6) if layout == "scattered" else 0.0
        blocks.add_block(spec, name, p, np.array([*pos_xy, z0 + p.edge_m / 2 + 1e-4]), yaw)
        objects.append(SceneObject(body=name, kind=f"block_{p.letter}", instance_id=i + 1))
    if layout == "tray":
        objects.append(SceneObject(body=TRAY_NAME, kind="tray", instance_id=len(objects) + 1, free=False))
    return objects
