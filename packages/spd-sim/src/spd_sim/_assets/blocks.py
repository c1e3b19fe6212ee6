"""Spelling blocks: wooden cubes with a capital letter on every face, textures drawn in code.

Each block is a free body with one box geom (edge 40-50 mm, mass from a wood density). Its letter is drawn
from a built-in 5 x 7 bitmap font, upscaled into a cube texture (`mjTEXTURE_CUBE`, six stacked square faces,
MuJoCo's face order +x, -x, +y, -y, +z, -z). Vowels and consonants are told apart by colour: vowels are drawn
on warm backgrounds (red, orange, yellow), consonants on cool ones (blue, green, teal), so a camera and an
operator see the class at a glance. Block frame: origin at the cube centre, axes along the edges.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from spd_sim._assets.bodies import add_free_body, friction, yaw_quat_wxyz
from spd_sim._sampling import Sampler

ALPHABET = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"
VOWELS = frozenset("AEIOU")
EDGE_RANGE_M = (0.040, 0.050)
DENSITY_RANGE_KG_M3 = (450.0, 750.0)
"""Pine to beech."""
FRICTION_RANGE = (0.5, 0.9)
TEXTURE_FACE_PX = 56
"""Face side in texels: the 5 x 7 glyph upscaled 6x (30 x 42 px) with a margin."""
GLYPH_SCALE = 6

VOWEL_COLORS: tuple[tuple[float, float, float], ...] = (
    (0.86, 0.20, 0.18),
    (0.95, 0.55, 0.12),
    (0.96, 0.80, 0.20),
)
CONSONANT_COLORS: tuple[tuple[float, float, float], ...] = (
    (0.20, 0.40, 0.85),
    (0.22, 0.65, 0.32),
    (0.15, 0.60, 0.65),
)
LETTER_INK = (0.08, 0.08, 0.10)

# 5 x 7 capitals, one string per row, '#' = ink.
_FONT_5X7: dict[str, tuple[str, ...]] = {
    "A": (" ### ", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"),
    "B": ("#### ", "#   #", "#   #", "#### ", "#   #", "#   #", "#### "),
    "C": (" ### ", "#   #", "#    ", "#    ", "#    ", "#   #", " ### "),
    "D": ("#### ", "#   #", "#   #", "#   #", "#   #", "#   #", "#### "),
    "E": ("#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#####"),
    "F": ("#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#    "),
    "G": (" ### ", "#   #", "#    ", "# ###", "#   #", "#   #", " ####"),
    "H": ("#   #", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"),
    "I": (" ### ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "),
    "J": ("  ###", "   # ", "   # ", "   # ", "   # ", "#  # ", " ##  "),
    "K": ("#   #", "#  # ", "# #  ", "##   ", "# #  ", "#  # ", "#   #"),
    "L": ("#    ", "#    ", "#    ", "#    ", "#    ", "#    ", "#####"),
    "M": ("#   #", "## ##", "# # #", "# # #", "#   #", "#   #", "#   #"),
    "N": ("#   #", "#   #", "##  #", "# # #", "#  ##", "#   #", "#   #"),
    "O": (" ### ", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "),
    "P": ("#### ", "#   #", "#   #", "#### ", "#    ", "#    ", "#    "),
    "Q": (" ### ", "#   #", "#   #", "#   #", "# # #", "#  # ", " ## #"),
    "R": ("#### ", "#   #", "#   #", "#### ", "# #  ", "#  # ", "#   #"),
    "S": (" ####", "#    ", "#    ", " ### ", "    #", "    #", "#### "),
    "T": ("#####", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  "),
    "U": ("#   #", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "),
    "V": ("#   #", "#   #", "#   #", "#   #", "#   #", " # # ", "  #  "),
    "W": ("#   #", "#   #", "#   #", "# # #", "# # #", "# # #", " # # "),
    "X": ("#   #", "#   #", " # # ", "  #  ", " # # ", "#   #", "#   #"),
    "Y": ("#   #", "#   #", " # # ", "  #  ", "  #  ", "  #  ", "  #  "),
    "Z": ("#####", "    #", "   # ", "  #  ", " #   ", "#    ", "#####"),
}


def is_vowel(letter: str) -> bool:
    return letter.upper() in VOWELS


def glyph_bitmap(letter: str) -> np.ndarray:
    """(7, 5) bool array of a capital letter, row 0 at the top."""
    letter = letter.upper()
    if letter not in _FONT_5X7:
        from spd_sim._errors import UnknownNameError

        raise UnknownNameError("letter", letter, ALPHABET)
    return np.array([[c == "#" for c in row] for row in _FONT_5X7[letter]], dtype=bool)


def face_image(letter: str, background_rgb: tuple[float, float, float]) -> np.ndarray:
    """(TEXTURE_FACE_PX, TEXTURE_FACE_PX, 3) uint8 image of one face: the glyph centred on the background."""
    glyph = np.kron(glyph_bitmap(letter), np.ones((GLYPH_SCALE, GLYPH_SCALE), dtype=bool))
    n = TEXTURE_FACE_PX
    image = np.empty((n, n, 3), dtype=np.uint8)
    image[:] = np.round(np.asarray(background_rgb) * 255).astype(np.uint8)
    # A darker border line around the face reads as the block's edge.
    image[:2, :] = image[-2:, :] = image[:, :2] = image[:, -2:] = (image[0, 0] * 0.6).astype(np.uint8)
    gh, gw = glyph.shape
    r0, c0 = (n - gh) // 2, (n - gw) // 2
    ink = np.round(np.asarray(LETTER_INK) * 255).astype(np.uint8)
    image[r0 : r0 + gh, c0 : c0 + gw][glyph] = ink
    return image


def cube_texture_data(letter: str, background_rgb: tuple[float, float, float]) -> np.ndarray:
    """(6 * TEXTURE_FACE_PX, TEXTURE_FACE_PX, 3) uint8: six faces stacked in MuJoCo's cube order.

    Each face image is turned by `_FACE_QUARTER_TURNS` (counter-clockwise quarter turns, found by rendering)
    so that the letter reads unmirrored from outside the block: upright on the four side faces with +z up,
    and unmirrored on the top and bottom faces.
    """
    face = face_image(letter, background_rgb)
    return np.ascontiguousarray(np.concatenate([np.rot90(face, k) for k in _FACE_QUARTER_TURNS], axis=0))


_FACE_QUARTER_TURNS = (1, 3, 2, 0, 1, 1)
"""Per cube face (+x, -x, +y, -y, +z, -z): how MuJoCo's cube mapping must be pre-rotated (np.rot90 k)."""


@dataclasses.dataclass(frozen=True)
class BlockParams:
    """One block: letter, edge [m], mass [kg], sliding friction, background colour (rgb in [0, 1])."""

    letter: str
    edge_m: float
    mass_kg: float
    friction: float
    color_rgb: tuple[float, float, float]

    @property
    def vowel(self) -> bool:
        return is_vowel(self.letter)


def sample_block(sampler: Sampler, key: str, letter: str, edge_m: float | None = None) -> BlockParams:
    """Letter given (the task decides the letters); size, density, friction and colour shade drawn.

    `edge_m` set means a shared edge for the set (blocks of one set match, as for a pyramid).
    """
    if edge_m is None:
        edge_m = sampler.uniform(f"{key}/edge_m", *EDGE_RANGE_M)
    density = sampler.uniform(f"{key}/density_kg_m3", *DENSITY_RANGE_KG_M3)
    friction = sampler.uniform(f"{key}/friction", *FRICTION_RANGE)
    palette = VOWEL_COLORS if is_vowel(letter) else CONSONANT_COLORS
    base = np.asarray(palette[sampler.integer(f"{key}/color", 0, len(palette))])
    shade = sampler.uniform(f"{key}/shade", 0.9, 1.05)
    color = tuple(float(c) for c in np.clip(base * shade, 0.0, 1.0))
    return BlockParams(
        letter=letter.upper(),
        edge_m=float(edge_m),
        mass_kg=float(density * edge_m**3),
        friction=float(friction),
        color_rgb=color,
    )


def add_block(
    spec: mujoco.MjSpec, name: str, params: BlockParams, pos_m: np.ndarray, yaw_rad: float
) -> mujoco.MjsBody:
    """A free block body at `pos_m` (centre, world frame), turned `yaw_rad` about world z."""
    texture = spec.add_texture(
        name=f"{name}_tex",
        type=mujoco.mjtTexture.mjTEXTURE_CUBE,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_NONE,
        width=TEXTURE_FACE_PX,
        height=6 * TEXTURE_FACE_PX,
        nchannel=3,
    )
    texture.data = cube_texture_data(params.letter, params.color_rgb).tobytes()
    material = spec.add_material(name=f"{name}_mat", rgba=[1.0, 1.0, 1.0, 1.0])
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = texture.name
    body = add_free_body(spec, name, pos_m, yaw_quat_wxyz(yaw_rad))
    half = params.edge_m / 2
    body.add_geom(
        name=f"{name}_geom",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[half, half, half],
        mass=params.mass_kg,
        material=material.name,
        rgba=[*params.color_rgb, 1.0],
        friction=friction(params.friction),
        condim=4,
    )
    return body
