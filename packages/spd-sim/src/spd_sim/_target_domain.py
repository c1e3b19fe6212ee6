"""The target domain: the sim's stand-in for the real world, "similar, but not identical" to pre-training.

    scene, sample = spd_sim.reset_task("mugs_hang_mug", 3, SceneConfig(domain=TargetDomain()))
    spd_sim.reconstruct(sample)  # the same target-domain scene, bitwise (the sample says it is one)

Pre-training data is collected in the source domain (`SceneConfig.domain = None`). A `TargetDomain` changes,
at scene build time, every visual and geometric property the real robot would see differently:

- object dimensions (`SIZE_CHANGES`): drawn at and beyond one edge of their source range instead of inside
  it (narrower, squatter mugs with a deeper, taller, thicker handle; cups with more taper; plates with a wider well, steeper
  rim and larger radius; slimmer, taller bottles; smaller letter blocks; longer, thicker, narrower bricks);
- object and table colours (`TARGET_PALETTES`, a palette per object family, none within
  `MIN_PALETTE_DISTANCE` of its source palette), the objects' specular highlights, and a wood-plank
  texture on the table (source: one flat colour);
- lighting: both lights moved, dimmed or brightened and tinted; another ambient level;
- camera poses: each of the three cameras (top and both wrist D405s) offset by a few millimetres and turned
  by a few degrees in its own frame.

Every value is drawn through the scene's `Sampler`. Size changes replace the source draw of the same key
(`mug_0/radius_m` holds the mug's real radius, which the scripted operator and the rubrics read) and consume
the random stream exactly as the source draw does, so object placements are those of the source scene of
the same seed. Everything else is drawn under `domain/...` keys after the scene's builder; their presence
in a task sample marks it as a target-domain sample, and rebuilding it (`reconstruct`) applies the domain
again from the recorded values alone (ranges are not needed to replay).
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence

import mujoco
import numpy as np

from spd_sim._assets import blocks as block_assets
from spd_sim._assets import bottles as bottle_assets
from spd_sim._assets import cups as cup_assets
from spd_sim._assets import dishes as dish_assets
from spd_sim._assets import jenga as jenga_assets
from spd_sim._assets import mugs as mug_assets
from spd_sim._errors import InvalidInputError
from spd_sim._robot import CAMERA_NAMES
from spd_sim._sampling import Sampler

DOMAIN_KEY_PREFIX = "domain/"
"""Sample keys of the values only the target domain draws."""


@dataclasses.dataclass(frozen=True)
class TargetDomain:
    """How the target domain differs from the source domain; every field is a range or bound that values
    are drawn from. The defaults are *the* target domain of SPD's sim experiments."""

    size_beyond_edge: tuple[float, float] = (0.0, 0.08)
    """[1] How far past the source range every dimension in `SIZE_CHANGES` is drawn, as a fraction of the
    range's edge e: uniform in [e (1 + lo), e (1 + hi)] past the upper edge ("larger") or
    [e (1 - hi), e (1 - lo)] below the lower edge ("smaller"). Default (0, 0.08): at the edge to 8 % past it."""
    brick_size_offset_m: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] = (
        (0.002, 0.004),
        (-0.0008, 0.0),
        (0.0006, 0.0015),
    )
    """[m] Jenga brick (length, width, height) offsets from the nominal 75 x 25 x 15 mm, each drawn per brick
    in its (low, high) range; replaces the source's +-0.4 mm tolerance. Default: 2-4 mm longer, 0-0.8 mm
    narrower (a tower layer packs bricks at nominal width + 0.5 mm, so none may be wider), 0.6-1.5 mm thicker."""
    color_shade: tuple[float, float] = (0.9, 1.05)
    """[1] Brightness factor on each target palette colour, drawn per object colour and for the table.
    Default (0.9, 1.05), the source blocks' shade range."""
    specular: tuple[float, float] = (0.05, 0.35)
    """[1] MuJoCo material specular of each object (source: MuJoCo's default 0.5, shininess 0.5), drawn per
    object; shininess is drawn in (0.1, 0.6). Default: matte to satin surfaces."""
    plank_width_m: tuple[float, float] = (0.09, 0.16)
    """[m] Width of the table's wood planks (the source table is one flat colour). Default 9-16 cm."""
    grain_contrast: tuple[float, float] = (0.04, 0.12)
    """[1] Brightness amplitude of the table's wood grain and plank-to-plank variation. Default 0.04-0.12."""
    light_offset_m: float = 0.25
    """[m] Both lights' positions move by up to +-this along each world axis (source key light at
    (0.3, 0, 1.6), fill light at (1.2, 0.6, 1.0)); each still aims at the point of the table it lit before."""
    light_diffuse_scale: tuple[float, float] = (0.6, 1.3)
    """[1] Factor on each light's source diffuse (key 0.7, fill 0.3), drawn per light. Default 0.6-1.3."""
    light_tint: float = 0.08
    """[1] Each light's diffuse colour channels move by up to +-this times its diffuse (warm or cool light;
    the source lights are white). Default 0.08."""
    ambient: tuple[float, float] = (0.12, 0.40)
    """[1] Headlight ambient (grey) level; the source's is 0.25. Default 0.12-0.40."""
    camera_offset_m: float = 0.004
    """[m] Each camera's position moves by up to +-this along each axis of its own frame (top camera in the
    world, wrist cameras in their palm). Default 4 mm."""
    camera_rotation_rad: float = float(np.deg2rad(2.0))
    """[rad] Each camera turns by a rotation vector (in its own frame) with every component up to +-this:
    at most sqrt(3) times it in all. Default 2 degrees per axis."""

    def __post_init__(self) -> None:
        ranges = {
            "size_beyond_edge": self.size_beyond_edge,
            "color_shade": self.color_shade,
            "specular": self.specular,
            "plank_width_m": self.plank_width_m,
            "grain_contrast": self.grain_contrast,
            "light_diffuse_scale": self.light_diffuse_scale,
            "ambient": self.ambient,
            **{f"brick_size_offset_m[{i}]": r for i, r in enumerate(self.brick_size_offset_m)},
        }
        for name, r in ranges.items():
            if len(r) != 2 or not r[0] <= r[1]:
                raise InvalidInputError(
                    f"TargetDomain.{name} must be a (low, high) range, low <= high; got {r}"
                )
        if len(self.brick_size_offset_m) != 3:
            raise InvalidInputError(
                f"TargetDomain.brick_size_offset_m needs 3 (low, high) ranges, length, width, height; got "
                f"{len(self.brick_size_offset_m)}"
            )
        if self.brick_size_offset_m[1][1] > jenga_assets.ACROSS_GAP_M:
            raise InvalidInputError(
                f"TargetDomain.brick_size_offset_m width offset must stay <= {jenga_assets.ACROSS_GAP_M} m (the "
                f"gap between bricks of a tower layer); got {self.brick_size_offset_m[1]}"
            )
        if not (self.size_beyond_edge[0] >= 0.0 and self.size_beyond_edge[1] < 1.0):
            raise InvalidInputError(
                f"TargetDomain.size_beyond_edge must lie in [0, 1); got {self.size_beyond_edge}"
            )
        for name in ("color_shade", "specular", "plank_width_m", "light_diffuse_scale", "ambient"):
            if getattr(self, name)[0] < 0.0:
                raise InvalidInputError(f"TargetDomain.{name} must be >= 0; got {getattr(self, name)}")
        for name in ("light_offset_m", "light_tint", "camera_offset_m", "camera_rotation_rad"):
            if not getattr(self, name) >= 0.0:
                raise InvalidInputError(f"TargetDomain.{name} must be >= 0; got {getattr(self, name)}")

    def beyond_edge(self, low: float, high: float, direction: int) -> tuple[float, float]:
        """The target range of a dimension whose source range is [low, high] (`direction` +1: larger)."""
        f_lo, f_hi = self.size_beyond_edge
        if direction > 0:
            return high * (1.0 + f_lo), high * (1.0 + f_hi)
        return low * (1.0 - f_hi), low * (1.0 - f_lo)


@dataclasses.dataclass(frozen=True)
class SizeChange:
    """One object dimension the target domain draws past its source range: the sample keys it applies to (a
    regular expression, whole key), +1 larger / -1 smaller, and what it is (for the README's table)."""

    key: str
    direction: int
    quantity: str


SIZE_CHANGES: tuple[SizeChange, ...] = (
    SizeChange(r"mug_\d+/radius_m", -1, "mug outer radius [m] (narrower mugs)"),
    SizeChange(r"mug_\d+/height_m", -1, "mug height [m] (squatter mugs)"),
    SizeChange(r"mug_\d+/handle_reach_m", +1, "mug handle inside depth [m]"),
    SizeChange(r"mug_\d+/handle_half_height_fraction", +1, "mug handle inside half-height / mug height"),
    SizeChange(r"mug_\d+/handle_bar_m", +1, "mug handle bar radius [m]"),
    SizeChange(r"cups/slope", +1, "cup wall taper [m/m]"),
    SizeChange(r"cups/bottom_radius_m", -1, "cup bottom radius [m]"),
    SizeChange(r"cups/height_m", -1, "cup height [m]"),
    SizeChange(r"plate_\d+/radius_m", +1, "plate radius [m]"),
    SizeChange(r"plate_\d+/well_fraction", +1, "plate well radius / plate radius (narrower rim)"),
    SizeChange(r"plate_\d+/rim_angle_rad", +1, "plate rim angle [rad] (steeper rim)"),
    SizeChange(r"plate_\d+/thickness_m", +1, "plate thickness [m]"),
    SizeChange(r"bottle_\d+/radius_m", -1, "bottle body radius (half-width) [m], per shape"),
    SizeChange(r"bottle_\d+/body_height_m", +1, "bottle body height [m], per shape"),
    SizeChange(r"bottle_\d+/neck_height_m", +1, "bottle neck height [m]"),
    SizeChange(r"block_\d+/edge_m", -1, "letter block edge [m]"),
    SizeChange(r"spelling/edge_m", -1, "letter block edge, shared set [m]"),
)
"""The dimensions the target domain changes; each source draw `sampler.uniform(key, low, high)` becomes a
draw in `TargetDomain.beyond_edge(low, high, direction)` under the same key."""

BRICK_SIZE_KEY = r"brick_\d+/size_tol_m"
"""The brick size draw (a (3,) offset from `BRICK_SIZE_M`) that `TargetDomain.brick_size_offset_m` replaces."""

_SIZE_PATTERNS = tuple((re.compile(c.key), c) for c in SIZE_CHANGES)
_BRICK_PATTERN = re.compile(BRICK_SIZE_KEY)

_OBJECT_SOURCE = (
    *cup_assets.CUP_COLORS,
    *mug_assets.MUG_COLORS,
    *bottle_assets.BOTTLE_COLORS,
    *bottle_assets.CAP_COLORS,
    *dish_assets.PLATE_COLORS,
)
SOURCE_PALETTES: dict[str, tuple[tuple[float, float, float], ...]] = {
    "object": _OBJECT_SOURCE,
    "wood": (*jenga_assets.WOOD_COLORS, mug_assets.TREE_COLOR[:3], (0.45, 0.30, 0.20)),
    "fixture": (bottle_assets.BIN_COLOR[:3], dish_assets.RACK_COLOR[:3]),
    "vowel": block_assets.VOWEL_COLORS,
    "consonant": block_assets.CONSONANT_COLORS,
    "table": ((0.55, 0.45, 0.35),),
}
"""The source colours of each family (the letter-block tray's colour is `_scenes.spelling_blocks`'s)."""
TARGET_PALETTES: dict[str, tuple[tuple[float, float, float], ...]] = {
    "object": (
        (0.05, 0.45, 0.45),  # deep teal
        (0.95, 0.55, 0.70),  # pink
        (0.60, 0.80, 0.20),  # lime
        (0.10, 0.12, 0.40),  # navy
        (0.70, 0.60, 0.90),  # lavender
        (0.75, 0.40, 0.25),  # terracotta
        (0.60, 0.95, 0.85),  # mint
        (0.75, 0.15, 0.50),  # magenta
    ),
    "wood": (
        (0.70, 0.32, 0.20),  # cherry
        (0.97, 0.93, 0.80),  # birch
        (0.30, 0.20, 0.13),  # walnut
        (0.66, 0.62, 0.55),  # grey-washed oak
    ),
    "fixture": (
        (0.05, 0.05, 0.06),  # black
        (0.12, 0.30, 0.20),  # dark green
        (0.35, 0.45, 0.60),  # steel blue
        (0.65, 0.12, 0.12),  # red
    ),
    "vowel": ((0.95, 0.40, 0.55), (0.80, 0.45, 0.05), (1.00, 0.65, 0.50)),  # warm still: rose, amber, coral
    "consonant": ((0.45, 0.30, 0.80), (0.45, 0.60, 0.15), (0.45, 0.75, 0.95)),  # cool: purple, olive, sky
    "table": (
        (0.82, 0.70, 0.52),  # light oak
        (0.36, 0.26, 0.20),  # dark stained
        (0.62, 0.58, 0.52),  # grey wash
        (0.80, 0.52, 0.36),  # red oak
    ),
}
"""The target domain's colours per family: every one at least `MIN_PALETTE_DISTANCE` (RGB, Euclidean) from
every source colour of its family (tested)."""
MIN_PALETTE_DISTANCE = 0.12
SHININESS = (0.1, 0.6)
"""[1] Range of each object material's shininess in the target domain."""
TABLE_TEXTURE_PX = 256
"""The table top's plank texture: TABLE_TEXTURE_PX x TABLE_TEXTURE_PX texels over the whole top face."""
_KIND_FAMILY = (
    ("jenga_brick", "wood"),
    ("mug_tree", "wood"),
    ("tray", "wood"),
    ("bin", "fixture"),
    ("dish_rack", "fixture"),
)


def family_of(kind: str) -> str:
    """The palette family of a `SceneObject.kind`: wood, fixture, vowel, consonant or (anything else) object."""
    if kind.startswith("block_"):
        return "vowel" if block_assets.is_vowel(kind.removeprefix("block_")) else "consonant"
    for prefix, family in _KIND_FAMILY:
        if kind == prefix:
            return family
    return "object"


def is_target_sample(values: dict) -> bool:
    """Whether recorded sample values were drawn in the target domain (they hold `domain/...` keys)."""
    return any(k.startswith(DOMAIN_KEY_PREFIX) for k in values)


class TargetSampler:
    """The scene's `Sampler` as scene builders see it in the target domain: the draws of `SIZE_CHANGES` and
    of brick sizes come from their target ranges, under their own keys; every other call goes to the sampler
    unchanged. `changed` maps each changed key to the (low, high) it was drawn in."""

    def __init__(self, sampler: Sampler, domain: TargetDomain):
        self.sampler = sampler
        self.domain = domain
        self.changed: dict[str, tuple[object, object]] = {}

    def uniform(self, key: str, low: float, high: float) -> float:
        for pattern, change in _SIZE_PATTERNS:
            if pattern.fullmatch(key):
                low, high = self.domain.beyond_edge(low, high, change.direction)
                self.changed[key] = (low, high)
                break
        return self.sampler.uniform(key, low, high)

    def uniform_vec(self, key: str, low: Sequence[float], high: Sequence[float]) -> np.ndarray:
        if _BRICK_PATTERN.fullmatch(key):
            low = [r[0] for r in self.domain.brick_size_offset_m]
            high = [r[1] for r in self.domain.brick_size_offset_m]
            self.changed[key] = (tuple(low), tuple(high))
        return self.sampler.uniform_vec(key, low, high)

    def __getattr__(self, name: str):
        return getattr(self.sampler, name)


def scene_domain(domain: TargetDomain | None, sampler: Sampler) -> TargetDomain | None:
    """The domain a scene is built in: `domain`, or, replaying a target-domain sample with none given, the
    target domain (its recorded values alone rebuild the scene; `TargetDomain`'s ranges are not used)."""
    if domain is None and sampler.replaying and is_target_sample(sampler.values):
        return TargetDomain()
    return domain


def apply_target_domain(
    spec: mujoco.MjSpec, sampler: Sampler, objects: Sequence, domain: TargetDomain
) -> None:
    """Recolour the objects and the table, texture the table, move and tint the lights and perturb the three
    cameras of a built (not yet compiled) scene `spec`, drawing every value under `domain/...` keys."""
    for obj in objects:
        _restyle_object(spec, sampler, obj, domain)
    _restyle_table(spec, sampler, domain)
    _relight(spec, sampler, domain)
    for name in CAMERA_NAMES:
        perturb_camera(spec.camera(name), sampler, f"{DOMAIN_KEY_PREFIX}camera/{name}", domain)


def _target_color(sampler: Sampler, key: str, family: str, domain: TargetDomain) -> np.ndarray:
    palette = TARGET_PALETTES[family]
    base = np.asarray(palette[sampler.integer(f"{key}/color", 0, len(palette))])
    shade = sampler.uniform(f"{key}/shade", *domain.color_shade)
    return np.clip(base * shade, 0.0, 1.0)


def _restyle_object(spec: mujoco.MjSpec, sampler: Sampler, obj, domain: TargetDomain) -> None:
    body = spec.body(obj.body)
    key = f"{DOMAIN_KEY_PREFIX}{obj.body}"
    family = family_of(obj.kind)
    geoms = list(body.geoms)
    if family in ("vowel", "consonant"):  # a letter block: its colour is in its cube texture
        rgb = _target_color(sampler, key, family, domain)
        letter = obj.kind.removeprefix("block_")
        texture = spec.texture(f"{obj.body}_tex")
        texture.data = block_assets.cube_texture_data(letter, tuple(rgb)).tobytes()
        for g in geoms:
            g.rgba = [*rgb, g.rgba[3]]
        material = spec.material(f"{obj.body}_mat")
    else:  # each distinct source colour of the body (a bottle's body and cap) gets its own target colour
        sources: list[tuple[float, ...]] = []
        for g in geoms:
            if tuple(g.rgba[:3]) not in sources:
                sources.append(tuple(g.rgba[:3]))
        targets = [_target_color(sampler, f"{key}/part_{j}", family, domain) for j in range(len(sources))]
        for g in geoms:
            g.rgba = [*targets[sources.index(tuple(g.rgba[:3]))], g.rgba[3]]
        material = spec.add_material(name=f"{DOMAIN_KEY_PREFIX}{obj.body}_mat", rgba=[1.0, 1.0, 1.0, 1.0])
        for g in geoms:
            g.material = material.name
    material.specular = sampler.uniform(f"{key}/specular", *domain.specular)
    material.shininess = sampler.uniform(f"{key}/shininess", *SHININESS)


def plank_texture(rgb: np.ndarray, plank_px: float, contrast: float, plank_shades: np.ndarray) -> np.ndarray:
    """(TABLE_TEXTURE_PX, TABLE_TEXTURE_PX, 3) uint8 wood planks: planks `plank_px` texels wide along the
    image rows, plank k at brightness `plank_shades[k % len]`, a sine grain along them, dark seams between."""
    n = TABLE_TEXTURE_PX
    rows, cols = np.meshgrid(np.arange(n, dtype=np.float64), np.arange(n, dtype=np.float64), indexing="ij")
    plank = np.floor(cols / plank_px).astype(np.int64)
    shade = plank_shades[plank % len(plank_shades)]
    grain = contrast * np.sin(2 * np.pi * (rows / 23.0 + 0.35 * np.sin(cols / 7.0 + plank)))
    seam = (cols - plank * plank_px) < 1.0
    value = np.where(seam, 0.6, shade + grain)
    image = np.clip(rgb[None, None, :] * value[..., None], 0.0, 1.0)
    return np.round(image * 255).astype(np.uint8)


def _restyle_table(spec: mujoco.MjSpec, sampler: Sampler, domain: TargetDomain) -> None:
    from spd_sim._scene import TABLE_SIZE_M

    key = f"{DOMAIN_KEY_PREFIX}table"
    rgb = _target_color(sampler, key, "table", domain)
    plank_m = sampler.uniform(f"{key}/plank_width_m", *domain.plank_width_m)
    contrast = sampler.uniform(f"{key}/grain_contrast", *domain.grain_contrast)
    shades = sampler.uniform_vec(f"{key}/plank_shades", [1.0 - contrast] * 4, [1.0 + contrast] * 4)
    plank_px = plank_m / (2 * TABLE_SIZE_M[1]) * TABLE_TEXTURE_PX  # planks across the table's width (y)
    texture = spec.add_texture(
        name=f"{key}_tex",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        width=TABLE_TEXTURE_PX,
        height=TABLE_TEXTURE_PX,
        nchannel=3,
    )
    texture.data = plank_texture(rgb, plank_px, contrast, shades).tobytes()
    material = spec.add_material(name=f"{key}_mat", rgba=[1.0, 1.0, 1.0, 1.0])
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = texture.name
    material.specular = sampler.uniform(f"{key}/specular", *domain.specular)
    table = spec.geom("table")
    table.material = material.name
    table.rgba = [1.0, 1.0, 1.0, 1.0]


def _relight(spec: mujoco.MjSpec, sampler: Sampler, domain: TargetDomain) -> None:
    for name in ("key", "fill"):
        light = spec.light(name)
        key = f"{DOMAIN_KEY_PREFIX}light/{name}"
        pos = np.array(light.pos, dtype=np.float64)
        direction = np.array(light.dir, dtype=np.float64)
        aim = pos + direction * (-pos[2] / direction[2])  # where it meets the table top (z = 0)
        d = domain.light_offset_m
        pos = pos + sampler.uniform_vec(f"{key}/offset_m", [-d] * 3, [d] * 3)
        light.pos = pos
        light.dir = (aim - pos) / np.linalg.norm(aim - pos)
        scale = sampler.uniform(f"{key}/diffuse_scale", *domain.light_diffuse_scale)
        tint = sampler.uniform_vec(f"{key}/tint", [-domain.light_tint] * 3, [domain.light_tint] * 3)
        light.diffuse = np.clip(np.array(light.diffuse) * scale * (1.0 + tint), 0.0, 1.0)
    level = sampler.uniform(f"{DOMAIN_KEY_PREFIX}light/ambient", *domain.ambient)
    spec.visual.headlight.ambient = [level] * 3


def perturb_camera(camera: mujoco.MjsCamera, sampler: Sampler, key: str, domain: TargetDomain) -> None:
    """Move `camera` by an offset and turn it by a rotation vector, both drawn in its own frame."""
    d, a = domain.camera_offset_m, domain.camera_rotation_rad
    offset = sampler.uniform_vec(f"{key}/offset_m", [-d] * 3, [d] * 3)
    rotvec = sampler.uniform_vec(f"{key}/rotation_rad", [-a] * 3, [a] * 3)
    quat = np.array(camera.quat, dtype=np.float64)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, quat)
    camera.pos = np.array(camera.pos, dtype=np.float64) + R.reshape(3, 3) @ offset
    turn = np.zeros(4)
    angle = float(np.linalg.norm(rotvec))
    mujoco.mju_axisAngle2Quat(turn, rotvec / angle if angle > 0 else np.array([1.0, 0.0, 0.0]), angle)
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, quat, turn)  # about the camera's own axes
    camera.quat = out


__all__ = [
    "DOMAIN_KEY_PREFIX",
    "SIZE_CHANGES",
    "SOURCE_PALETTES",
    "TARGET_PALETTES",
    "SizeChange",
    "TargetDomain",
    "TargetSampler",
    "apply_target_domain",
    "family_of",
    "is_target_sample",
    "plank_texture",
    "scene_domain",
]
