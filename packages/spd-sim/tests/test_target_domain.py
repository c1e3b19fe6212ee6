"""The target domain (`spd_sim.TargetDomain`, `SceneConfig.domain`): drawn values within their documented
ranges, exact reconstruction, camera perturbations within bounds, and the source domain bitwise unchanged."""

from __future__ import annotations

import dataclasses
import hashlib
import re

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import spd_sim
from spd_sim import InvalidInputError, InvalidTaskSample, Sampler, SceneConfig, TargetDomain
from spd_sim._assets import cups as cup_assets
from spd_sim._assets import dishes as dish_assets
from spd_sim._assets import jenga as jenga_assets
from spd_sim._scene import add_table
from spd_sim._scenes.registry import scene_builder
from spd_sim._target_domain import (
    BRICK_SIZE_KEY,
    MIN_PALETTE_DISTANCE,
    SHININESS,
    SIZE_CHANGES,
    SOURCE_PALETTES,
    TARGET_PALETTES,
    TargetSampler,
)

TARGET = SceneConfig(domain=TargetDomain())
DOMAIN = TargetDomain()


def model_digest(model: mujoco.MjModel) -> str:
    """sha256 over every numeric array of the compiled model and its options, by attribute name; names and
    file paths are left out (the menagerie's location differs between machines, and mj_saveModel's bytes
    carry it)."""
    h = hashlib.sha256()
    for name in sorted(dir(model)):
        if (
            name.startswith(("_", "name_"))
            or "path" in name
            or name in ("names", "text_data", "text_adr", "text_size")
        ):
            continue
        value = getattr(model, name)
        if isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
            h.update(name.encode())
            h.update(np.ascontiguousarray(value).tobytes())
    for name in sorted(dir(model.opt)):
        value = getattr(model.opt, name)
        if not name.startswith("_") and isinstance(value, (int, float, np.ndarray)):
            h.update(name.encode())
            h.update(np.asarray(value).tobytes())
    return h.hexdigest()


# Digests of the source domain before the target domain existed (commit 02a877d, MuJoCo 4.0.1; the same digests
# with the menagerie at two different paths): model arrays and initial qpos. A change here changes every
# pre-training scene; re-pin only if that is what you meant.
PINNED_MUJOCO = "4.0.1"
PINNED_SOURCE = {
    # Re-pinned for issue 18 (Jenga pads 1 mm, solimp 0.95-0.99, damping ratio 2; brick heights +-0.1 mm).
    ("jenga_tower_extract", 3): (
        "aba24ced56f997e9d4566f412df3a8b995440bffb2b925f6a9f6b0cabceafc61",
        "c536f8c9331b7725d1cdd22dfc8a76a354dd361fda7bcdbd6b54cca4a4fbe04b",
    ),
    ("mugs_hang_mug", 1): (
        "c7b57536c1a165ffe42c35672b144e25abb6d281f25d77b2d17b848fbc10aea8",
        "a757384a16bbe49fad3a240f732c6fa824e8eb4af2f61d0de19f30726edcdf7b",
    ),
}


@pytest.mark.parametrize(("task", "seed"), sorted(PINNED_SOURCE))
def test_source_domain_is_bitwise_what_it_was(task, seed):
    if mujoco.__version__ != PINNED_MUJOCO:
        pytest.skip(f"digests pinned with MuJoCo {PINNED_MUJOCO}, this is {mujoco.__version__}")
    scene, sample = spd_sim.reset_task(task, seed, SceneConfig(domain=None))
    assert (
        model_digest(scene.model),
        hashlib.sha256(scene.data.qpos.tobytes()).hexdigest(),
    ) == PINNED_SOURCE[(task, seed)]
    assert not any(k.startswith("domain/") for k in sample.values)


def test_source_domain_is_the_plain_build():
    """domain=None compiles exactly what table + robot + builder + physics compile without the domain code."""
    scene, sample = spd_sim.reset_task("bottles_toss_in_bin", 5, SceneConfig())
    spec = mujoco.MjSpec()
    spec.modelname = "spd_bottles"
    spec.compiler.degree = False
    sampler = Sampler(values=sample.values)
    add_table(spec, sampler)
    spd_sim.add_robot(spec)
    scene_builder("bottles")(spec, sampler, {})
    spd_sim.apply_physics_options(spec, spd_sim.DEFAULT_PHYSICS)
    assert model_digest(spec.compile()) == model_digest(scene.model)


class RangeSpy(Sampler):
    """A drawing sampler that also remembers the (low, high) of every uniform draw."""

    def __init__(self, seed: int):
        super().__init__(seed=seed)
        self.ranges: dict[str, tuple] = {}

    def uniform(self, key, low, high):
        self.ranges[key] = (low, high)
        return super().uniform(key, low, high)

    def uniform_vec(self, key, low, high):
        self.ranges[key] = (tuple(low), tuple(high))
        return super().uniform_vec(key, low, high)


def source_ranges(task: str, seed: int) -> dict[str, tuple]:
    t = spd_sim.tasks.get(task)
    spy = RangeSpy(seed)
    if t.draw is not None:
        t.draw(spy)
    spec = mujoco.MjSpec()
    add_table(spec, spy)
    scene_builder(t.scene)(spec, spy, dict(t.options))
    return spy.ranges


def camera_frame_change(source: mujoco.MjModel, target: mujoco.MjModel, cam: int) -> tuple[np.ndarray, float]:
    """(offset in the source camera's frame (3,) [m], rotation angle [rad]) from the source to the target camera."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, source.cam_quat[cam])
    offset = R.reshape(3, 3).T @ (target.cam_pos[cam] - source.cam_pos[cam])
    q_rel = np.zeros(4)
    q_inv = np.zeros(4)
    mujoco.mju_negQuat(q_inv, source.cam_quat[cam])
    mujoco.mju_mulQuat(q_rel, q_inv, target.cam_quat[cam])
    return offset, 2 * float(np.arccos(min(1.0, abs(q_rel[0]))))


def check_domain_values(values: dict, domain: TargetDomain) -> None:
    """Every `domain/...` value within the range `TargetDomain` documents for it."""
    for key, v in values.items():
        if not key.startswith("domain/"):
            continue
        leaf = key.rsplit("/", 1)[1]
        v = np.asarray(v, dtype=np.float64)
        if leaf == "color":
            assert 0 <= v < max(len(p) for p in TARGET_PALETTES.values()), key
        elif leaf == "shade":
            assert domain.color_shade[0] <= v <= domain.color_shade[1], key
        elif leaf == "specular":
            assert domain.specular[0] <= v <= domain.specular[1], key
        elif leaf == "shininess":
            assert SHININESS[0] <= v <= SHININESS[1], key
        elif leaf == "plank_width_m":
            assert domain.plank_width_m[0] <= v <= domain.plank_width_m[1], key
        elif leaf in ("grain_contrast",):
            assert domain.grain_contrast[0] <= v <= domain.grain_contrast[1], key
        elif leaf == "plank_shades":
            assert np.all(np.abs(v - 1.0) <= domain.grain_contrast[1]), key
        elif key.startswith("domain/light/") and leaf == "offset_m":
            assert np.all(np.abs(v) <= domain.light_offset_m), key
        elif leaf == "diffuse_scale":
            assert domain.light_diffuse_scale[0] <= v <= domain.light_diffuse_scale[1], key
        elif leaf == "tint":
            assert np.all(np.abs(v) <= domain.light_tint), key
        elif leaf == "ambient":
            assert domain.ambient[0] <= v <= domain.ambient[1], key
        elif key.startswith("domain/camera/") and leaf == "offset_m":
            assert v.shape == (3,) and np.all(np.abs(v) <= domain.camera_offset_m), key
        elif leaf == "rotation_rad":
            assert v.shape == (3,) and np.all(np.abs(v) <= domain.camera_rotation_rad), key
        else:
            raise AssertionError(f"undocumented target-domain value {key}")


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    task=st.sampled_from(["mugs_hang_mug", "cups_pyramid", "dishes_rack_dishes", "bottles_toss_in_bin"]),
)
def test_target_draws_within_ranges_and_rebuilds_exactly(seed, task):
    scene, sample = spd_sim.reset_task(task, seed, TARGET)
    source, source_sample = spd_sim.reset_task(task, seed)
    ranges = source_ranges(task, seed)
    changed = 0
    for key, v in sample.values.items():
        rule = next((c for c in SIZE_CHANGES if re.fullmatch(c.key, key)), None)
        if rule is None:
            if not key.startswith("domain/"):  # every other draw is the source draw: same stream, same value
                assert v == source_sample.values[key], key
            continue
        changed += 1
        low, high = ranges[key]
        lo_t, hi_t = DOMAIN.beyond_edge(low, high, rule.direction)
        assert lo_t <= v <= hi_t, (key, v, lo_t, hi_t)
        assert (lo_t >= high) if rule.direction > 0 else (hi_t <= low), key  # at or past the source edge
    assert changed > 0
    check_domain_values(sample.values, DOMAIN)
    # Cameras: offset and rotation in the camera's own frame within the bounds, relative to the source scene.
    for cam in range(scene.model.ncam):
        offset, angle = camera_frame_change(source.model, scene.model, cam)
        assert np.all(np.abs(offset) <= DOMAIN.camera_offset_m + 1e-12)
        assert angle <= np.sqrt(3) * DOMAIN.camera_rotation_rad + 1e-9
    # The sample alone rebuilds the target scene bitwise (no config needed: its domain keys say it is one).
    again = spd_sim.reconstruct(sample.to_json())
    assert model_digest(again.model) == model_digest(scene.model)
    assert np.array_equal(again.data.qpos, scene.data.qpos)
    assert model_digest(source.model) != model_digest(scene.model)


@pytest.mark.parametrize("seed", [0, 7])
def test_jenga_bricks_in_their_target_sizes(seed):
    scene, sample = spd_sim.reset_task("jenga_tower_extract", seed, TARGET)
    n = 0
    for key, v in sample.values.items():
        if re.fullmatch(BRICK_SIZE_KEY, key):
            n += 1
            for axis, (lo, hi) in enumerate(DOMAIN.brick_size_offset_m):
                assert lo <= v[axis] <= hi
    assert n == jenga_assets.N_BRICKS
    g = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_GEOM, "brick_00_geom")
    length = 2 * scene.model.geom_size[g][0]
    assert jenga_assets.BRICK_SIZE_M[0] + 0.002 <= length <= jenga_assets.BRICK_SIZE_M[0] + 0.004


def test_every_size_change_applies_somewhere():
    """Each rule of SIZE_CHANGES matches a draw of some task (a renamed key would silently drop it)."""
    seen: set[str] = set()
    for task in ["mugs_hang_mug", "cups_pyramid", "dishes_rack_dishes", "bottles_toss_in_bin",
                 "jenga_tower", "spelling_blocks_spelling", "spelling_blocks_pyramid"]:  # fmt: skip
        t = spd_sim.tasks.get(task)
        sampler = TargetSampler(Sampler(seed=1), DOMAIN)
        if t.draw is not None:
            t.draw(sampler)
        spec = mujoco.MjSpec()
        add_table(spec, sampler)
        scene_builder(t.scene)(spec, sampler, dict(t.options))
        for key in sampler.changed:
            seen.update(c.key for c in SIZE_CHANGES if re.fullmatch(c.key, key))
            seen.update([BRICK_SIZE_KEY] if re.fullmatch(BRICK_SIZE_KEY, key) else [])
    assert seen == {c.key for c in SIZE_CHANGES} | {BRICK_SIZE_KEY}


def test_target_palettes_differ_from_source():
    lo, hi = DOMAIN.color_shade
    for family, palette in TARGET_PALETTES.items():
        source = np.asarray(SOURCE_PALETTES[family])
        for rgb in palette:
            for shade in (lo, 1.0, hi):
                d = np.linalg.norm(source - np.clip(np.asarray(rgb) * shade, 0, 1), axis=1).min()
                assert d >= MIN_PALETTE_DISTANCE, (family, rgb, shade, d)


def test_target_shapes_still_fit_their_layouts():
    """The extreme target sizes keep the layouts valid: nested cups keep a wall gap, a plate fits a rack slot
    between the pins, a brick is no wider than a tower layer packs it."""
    hi_f = DOMAIN.size_beyond_edge[1]
    slope = 0.15 * (1 + hi_f)
    for bottom in (0.030 * (1 - hi_f), 0.030):
        for height in (0.085 * (1 - hi_f), 0.085):
            cup = cup_assets.CupParams(bottom, height, slope, 0.02, 0.5, (1, 1, 1, 1))
            assert cup.nest_gap_m > 0
    r = dish_assets.PLATE_RADIUS_RANGE_M[1] * (1 + hi_f)
    plate = dish_assets.PlateParams(
        r, r * 0.7 * (1 + hi_f), 0.006 * (1 + hi_f), 0.35 * (1 + hi_f), 0.5, 0.5, (1,) * 4
    )
    assert plate.depth_m < dish_assets.RACK_SLOT_PITCH_M - 2 * dish_assets.RACK_PIN_RADIUS_M
    assert DOMAIN.brick_size_offset_m[1][1] <= jenga_assets.ACROSS_GAP_M


def test_target_tower_and_nest_stand():
    """Built in the target domain, the Jenga tower and the cup pyramid stand through 0.5 s of physics: no object
    moves more than it does settling in the source domain (the padded tower settles by up to ~1 cm) plus 5 mm."""
    for task in ("jenga_tower_extract", "cups_pyramid"):
        moved = []
        for config in (SceneConfig(), TARGET):
            scene, _ = spd_sim.reset_task(task, 2, config)
            start = scene.object_positions()
            for _ in range(30):
                scene.step()
            moved.append(np.linalg.norm(scene.object_positions() - start, axis=1).max())
        assert moved[1] < moved[0] + 0.005, (task, moved)


def test_a_source_sample_does_not_replay_as_target():
    _, sample = spd_sim.reset_task("mugs_hang_mug", 4)
    with pytest.raises(InvalidTaskSample, match="domain/"):
        spd_sim.reconstruct(sample, TARGET)


@pytest.mark.parametrize(
    ("field", "value", "ok"),
    [
        ("brick_size_offset_m", ((0.002, 0.004), (-0.0008, jenga_assets.ACROSS_GAP_M), (0.0, 0.001)), True),
        (
            "brick_size_offset_m",
            ((0.002, 0.004), (-0.0008, jenga_assets.ACROSS_GAP_M + 1e-5), (0.0, 0.001)),
            False,
        ),
        ("size_beyond_edge", (0.0, 0.99), True),
        ("size_beyond_edge", (0.0, 1.0), False),
        ("size_beyond_edge", (0.1, 0.05), False),
        ("camera_offset_m", 0.0, True),
        ("camera_offset_m", -1e-6, False),
        ("ambient", (-0.01, 0.2), False),
    ],
)
def test_target_domain_validates(field, value, ok):
    if ok:
        assert getattr(dataclasses.replace(DOMAIN, **{field: value}), field) == value
    else:
        with pytest.raises(InvalidInputError, match=field):
            dataclasses.replace(DOMAIN, **{field: value})
