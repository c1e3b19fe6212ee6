"""What the operator sees is what MuJoCo renders: colours and textures of every scene's objects, in the WebXR
page (spd-vr, headless Chromium) and in the Viser view (spd-sim's `SceneView`), against MuJoCo's own render
of the same state from the same viewpoint.

For each object, the pixels where MuJoCo's segmentation shows it (eroded, not covered by the robot) are
compared between MuJoCo's image and the browser's screenshot:
* colour: the hue of the median colour differs by at most `HUE_TOLERANCE_DEG`, and the browser's colour keeps
  at least `MIN_SATURATION_RATIO` of MuJoCo's saturation (hue and saturation, not RGB: MuJoCo's lights add up
  past 1 and clip bright colours, the browsers light differently; neither moves a hue far); a geom MuJoCo
  shows unsaturated (grey, white) must not show saturated (`GREY_SATURATION`); geoms in shadow
  (`DARK_VALUE`) are not compared;
* texture (the spelling blocks' letters): the luminance over those pixels correlates with MuJoCo's by at
  least `TEXTURE_MIN_CORRELATION` (a letter drawn where MuJoCo draws it; a plain block scores about 0).
Screenshots and MuJoCo's renders are written to the test's output folder.
"""

from __future__ import annotations

import io
import os
import time

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("MENAGERIE_ROOT", "/work/shared/menagerie")

import mujoco
from PIL import Image

pytestmark = pytest.mark.browser

WIDTH_PX, HEIGHT_PX = 640, 480
CAMERA_POSITION_M = np.array([0.1, 0.0, 0.55])
"""Above the robot bases, looking forward and down at the workspace (MuJoCo world frame)."""
CAMERA_TARGET_M = np.array([0.42, 0.0, 0.0])
FOVY_DEG = 45.0
EXPOSURE = 0.5
"""MuJoCo's lights scaled by this for the reference render (see `_mujoco_render`)."""
HUE_TOLERANCE_DEG = 15.0
"""Measured with the colours right: at most ~17 deg (MuJoCo's clipped wood and yellow); the neighbouring
block colours red and orange are ~20 deg apart as MuJoCo draws them, yellow and orange ~25 deg."""
MIN_SATURATION_RATIO = 0.4
GREY_SATURATION = 0.15
"""Saturation (max - min) / max below which a colour counts as grey (a white block is 0)."""
DARK_VALUE = 40
"""Geoms whose median colour is darker than this (max channel, 0-255) in MuJoCo's render are not compared:
their hue and saturation are noise."""
TEXTURE_MIN_CORRELATION = 0.5
MIN_PIXELS = 40
"""Objects showing fewer interior pixels than this (occluded, out of view) are not compared."""
SCENES = ("spelling_blocks", "jenga", "dishes", "mugs", "cups", "bottles")


# --------------------------------------------------------------------------------------------- helpers


def _mujoco_render(
    scene, tmp_path, name: str, width_px: int = WIDTH_PX, height_px: int = HEIGHT_PX
) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) uint8 MuJoCo image and (H, W) geom id per pixel (-1: none) from the test viewpoint."""
    import copy

    from spd_sim import render_geom_groups

    # MuJoCo's render of the scene's colours and textures at half exposure, without specular highlights:
    # at full exposure its lights add up past 1 and clip bright colours to white.
    model, data = copy.deepcopy(scene.model), scene.data
    model.light_diffuse *= EXPOSURE
    model.light_ambient *= EXPOSURE
    model.light_specular[:] = 0.0
    model.vis.headlight.diffuse[:] = np.asarray(model.vis.headlight.diffuse) * EXPOSURE
    model.vis.headlight.ambient[:] = np.asarray(model.vis.headlight.ambient) * EXPOSURE
    model.vis.headlight.specular[:] = 0.0
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width_px)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height_px)
    model.vis.global_.fovy = FOVY_DEG
    forward = CAMERA_TARGET_M - CAMERA_POSITION_M
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = CAMERA_TARGET_M
    cam.distance = float(np.linalg.norm(forward))
    cam.azimuth = float(np.degrees(np.arctan2(forward[1], forward[0])))
    cam.elevation = float(np.degrees(np.arcsin(forward[2] / np.linalg.norm(forward))))
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = render_geom_groups(model)
    with mujoco.Renderer(model, height_px, width_px) as renderer:
        renderer.update_scene(data, cam, opt)
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0  # browsers draw no shadows
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        rgb = renderer.render().copy()
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, cam, opt)
        seg = renderer.render()
    geom = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
    Image.fromarray(rgb).save(tmp_path / f"{name}_mujoco.png")
    return rgb, geom


def _erode(mask: np.ndarray, px: int) -> np.ndarray:
    out = mask.copy()
    for _ in range(px):
        inner = out.copy()
        inner[1:] &= out[:-1]
        inner[:-1] &= out[1:]
        inner[:, 1:] &= out[:, :-1]
        inner[:, :-1] &= out[:, 1:]
        out = inner
    return out


def _hue_saturation(rgb: np.ndarray) -> tuple[float, float]:
    """Hue [deg] and saturation (max - min) / max of one RGB colour."""
    r, g, b = (float(c) for c in rgb)
    hi, lo = max(r, g, b), min(r, g, b)
    hue = float(np.degrees(np.arctan2(np.sqrt(3) * (g - b), 2 * r - g - b))) % 360
    return hue, (hi - lo) / hi if hi > 0 else 0.0


def _colour_mismatch(mujoco_rgb: np.ndarray, browser_rgb: np.ndarray) -> str | None:
    """Why two median colours do not match (see module docstring), or None."""
    hue_a, sat_a = _hue_saturation(mujoco_rgb)
    hue_b, sat_b = _hue_saturation(browser_rgb)
    said = f"MuJoCo {np.round(mujoco_rgb)}, browser {np.round(browser_rgb)}"
    if max(mujoco_rgb) < DARK_VALUE:
        return None  # in shadow in MuJoCo's view: neither hue nor saturation says anything
    if sat_a < GREY_SATURATION:
        return (
            f"grey in MuJoCo, saturation {sat_b:.2f} in the browser ({said})"
            if sat_b > 2 * GREY_SATURATION
            else None
        )
    if sat_b < MIN_SATURATION_RATIO * sat_a:
        return f"saturation {sat_b:.2f}, MuJoCo's {sat_a:.2f} ({said})"
    dhue = abs((hue_a - hue_b + 180) % 360 - 180)
    if dhue > HUE_TOLERANCE_DEG:
        return f"hue differs by {dhue:.0f} deg ({said})"
    return None


def _compare_objects(scene, mj_rgb: np.ndarray, mj_geom: np.ndarray, shot: np.ndarray) -> list[str]:
    """Per-object mismatches between MuJoCo's image and the browser's (empty: they agree)."""
    model = scene.model
    problems, compared, worst_corr = [], 0, []
    for obj in scene.objects:
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, obj.body)
        seen = False
        for g in range(model.body_geomadr[body], model.body_geomadr[body] + model.body_geomnum[body]):
            mask = _erode(mj_geom == g, 2)
            if mask.sum() < MIN_PIXELS:
                continue
            seen = True
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"{obj.body} geom {g}"
            a, b = mj_rgb[mask], shot[mask]
            problem = _colour_mismatch(np.median(a, axis=0), np.median(b, axis=0))
            if problem:
                problems.append(f"{name}: {problem}")
            mat = model.geom_matid[g]
            if mat >= 0 and model.mat_texid[mat].max() >= 0:
                la, lb = a.astype(np.float64).mean(1), b.astype(np.float64).mean(1)
                corr = float(np.corrcoef(la, lb)[0, 1]) if la.std() > 0 and lb.std() > 0 else 0.0
                worst_corr.append(corr)
                if corr < TEXTURE_MIN_CORRELATION:
                    problems.append(f"{name}: texture luminance correlation {corr:.2f}")
        compared += seen
    assert compared >= min(3, len(scene.objects)), f"only {compared} objects in view"
    print(
        f"compared {compared} objects"
        + (f", lowest texture correlation {min(worst_corr):.2f}" if worst_corr else "")
    )
    return problems


_HIDE_VISER_PANELS_CSS = (
    "[class*='mantine-Paper-root'], [class*='mantine-Notification'] { visibility: hidden !important; }"
)
_LARGEST_CANVAS_JS = """(() => {
  let best = null;
  for (const c of document.querySelectorAll('canvas')) {
    const r = c.getBoundingClientRect();
    if (!best || r.width * r.height > best.width * best.height) best = r;
  }
  return { x: best.x, y: best.y, width: Math.floor(best.width), height: Math.floor(best.height) };
})()"""


def _png(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


# ------------------------------------------------------------------------------------------ WebXR page


@pytest.fixture(scope="module")
def retargeter():
    from spd_retarget import Retargeter

    return Retargeter()


@pytest.mark.parametrize("scene_name", SCENES)
def test_webxr_page_shows_the_colours_and_textures_mujoco_renders(browser, retargeter, tmp_path, scene_name):
    from spd_vr import Collection, CollectionConfig, ServerConfig, SimLoop, SimServer

    collection = Collection(CollectionConfig(scene=scene_name, out_dir=None, seed=3))
    server = SimServer(SimLoop(collection, retargeter), ServerConfig(port=0))
    server.start()
    page = browser.new_page(viewport={"width": WIDTH_PX, "height": HEIGHT_PX})
    try:
        server.sim.submit_action("pause").result(timeout=30)  # a frozen state for both renderers
        page.goto(server.url)
        page.wait_for_function(
            "window.spdVr && window.spdVr.state.scene && "
            "window.spdVr.state.meshesReceived === window.spdVr.state.bodies && "
            "window.spdVr.state.texturesReceived === window.spdVr.state.textures && "
            "window.spdVr.state.posesReceived > 3",
        )
        page.evaluate(
            f"window.spdVr.setView({CAMERA_POSITION_M.tolist()}, {CAMERA_TARGET_M.tolist()}, {FOVY_DEG})"
        )
        page.evaluate(
            "document.getElementById('hud') && (document.getElementById('hud').style.display='none')"
        )
        page.evaluate(
            "document.getElementById('enter-vr') && (document.getElementById('enter-vr').style.display='none')"
        )
        n = page.evaluate("window.spdVr.state.rendered")
        page.wait_for_function(f"window.spdVr.state.rendered > {n + 3}")
        shot = _png(page.screenshot(path=str(tmp_path / f"{scene_name}_webxr.png")))
        scene = server.sim.collection.scene
        mj_rgb, mj_geom = _mujoco_render(scene, tmp_path, scene_name)
        problems = _compare_objects(scene, mj_rgb, mj_geom, shot)
        assert not problems, "\n".join(problems)
    finally:
        page.close()
        server.stop()


# ----------------------------------------------------------------------------------------- Viser view


VIEW_SETTLE_S = 30.0
"""Longest wait for the Viser view to show the scene (it took ~4 s per scene on the loaded 2-core box)."""


@pytest.mark.parametrize("scene_name", SCENES)
def test_viser_view_shows_the_colours_and_textures_mujoco_renders(browser, free_port, tmp_path, scene_name):
    import viser

    from spd_sim import SceneView, build_scene

    scene = build_scene(scene_name, seed=3)
    server = viser.ViserServer(host="127.0.0.1", port=free_port, verbose=False)
    server.scene.set_up_direction("+z")
    page = browser.new_page(viewport={"width": WIDTH_PX, "height": HEIGHT_PX})
    try:
        view = SceneView(server, scene.model, show_cameras=False)
        view.update(scene.data)
        page.goto(f"http://127.0.0.1:{free_port}/", wait_until="load")
        page.wait_for_selector("canvas")
        deadline = time.monotonic() + 30
        while not server.get_clients():
            assert time.monotonic() < deadline, "the page never connected"
            time.sleep(0.05)
        client = next(iter(server.get_clients().values()))
        client.camera.up_direction = (0.0, 0.0, 1.0)
        client.camera.fov = np.radians(FOVY_DEG)
        client.camera.position = tuple(CAMERA_POSITION_M)
        client.camera.look_at = tuple(CAMERA_TARGET_M)
        page.add_style_tag(content=_HIDE_VISER_PANELS_CSS)  # the control panel and notices cover the view
        box = page.evaluate(_LARGEST_CANVAS_JS)  # the 3-D view (beside Viser's control panel)
        # Meshes and the camera arrive over the WebSocket and SwiftShader draws them: compare until the view
        # matches or VIEW_SETTLE_S passed (a view still loading mismatches: objects show background or sit
        # elsewhere), then report the last comparison's problems.
        deadline = time.monotonic() + VIEW_SETTLE_S
        mujoco_view = None
        while True:
            shot = _png(page.screenshot(path=str(tmp_path / f"{scene_name}_viser.png"), clip=box))
            if mujoco_view is None:
                mujoco_view = _mujoco_render(scene, tmp_path, scene_name, shot.shape[1], shot.shape[0])
            problems = _compare_objects(scene, *mujoco_view, shot)
            if not problems or time.monotonic() > deadline:
                break
            time.sleep(0.25)
        assert not problems, "\n".join(problems)
    finally:
        page.close()
        server.stop()
