"""The Viser view in a real headless Chromium: the page connects and draws the scene (not a blank canvas)."""

import importlib.util
import threading
import time

import numpy as np
import pytest

from spd_sim import _body_meshes as body_meshes
from spd_sim import _tasks as tasks
from spd_sim._viser_view import serve_scene

needs_viser = pytest.mark.skipif(
    importlib.util.find_spec("viser") is None, reason="the Viser view needs the viz extra: spd-sim[viz]"
)


def test_every_robot_body_has_geometry_to_draw_even_without_visual_meshes():
    scene = tasks.build_scene("jenga", seed=0)
    drawn = {m.body_name for m in body_meshes.body_meshes(scene.model)}
    for side in ("left", "right"):
        for body in (f"{side}_link_2", f"{side}_hand_C_MC", f"{side}_index_DP"):
            assert body in drawn
    assert "brick_00" in drawn


def test_meshes_are_in_body_frames_with_colours():
    scene = tasks.build_scene("jenga", seed=0)
    mesh = next(m for m in body_meshes.body_meshes(scene.model) if m.body_name == "brick_00")
    extent = mesh.vertices_m.max(0) - mesh.vertices_m.min(0)
    np.testing.assert_allclose(sorted(extent), sorted([0.015, 0.025, 0.075]), atol=1e-3)
    assert mesh.colors_rgba.shape == (len(mesh.vertices_m), 4) and mesh.colors_rgba.dtype == np.uint8


def _screenshot_stats(png: bytes) -> tuple[float, int]:
    import cv2

    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    return float(img.std()), len(np.unique(img.reshape(-1, 3) // 16, axis=0))


@pytest.mark.browser
@needs_viser
def test_viser_page_renders_the_scene_in_chromium(browser, free_port, tmp_path):
    scene = tasks.build_scene("jenga", seed=0)
    ready, stop = threading.Event(), threading.Event()
    thread = threading.Thread(
        target=serve_scene, kwargs=dict(scene=scene, port=free_port, ready=ready, stop=stop), daemon=True
    )
    thread.start()
    try:
        assert ready.wait(60)
        page = browser.new_page(viewport={"width": 960, "height": 640})
        page.goto(f"http://127.0.0.1:{free_port}/", wait_until="load")
        page.wait_for_selector("canvas")
        time.sleep(6)  # meshes arrive over the WebSocket; SwiftShader draws them
        png = page.screenshot(path=str(tmp_path / "viser.png"))
        empty = browser.new_page(viewport={"width": 960, "height": 640})
        empty.set_content("<html><body style='background:#fff'></body></html>")
        _, blank_colours = _screenshot_stats(empty.screenshot())
        std, colours = _screenshot_stats(png)
        assert std > 10 and colours > blank_colours + 20, (std, colours)
        assert float(scene.data.time) > 0.0  # the sim ran while being viewed
    finally:
        stop.set()
        thread.join(10)


def test_without_viser_the_view_raises_the_packages_error_naming_the_extra(monkeypatch):
    import sys

    from spd_sim._errors import MissingDependencyError, SpdSimError

    monkeypatch.setitem(sys.modules, "viser", None)  # as if the viz extra were not installed
    with pytest.raises(MissingDependencyError, match=r"spd-sim\[viz\]") as info:
        serve_scene(tasks.build_scene("jenga", seed=0), duration_s=0.0)
    assert isinstance(info.value, SpdSimError) and isinstance(info.value, ImportError)


@needs_viser
def test_viser_url_is_the_port_viser_really_took_and_a_reachable_host():
    import socket

    import viser

    from spd_sim import served_url, viser_url

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)  # moves to a free port
        try:
            assert server.get_port() != port
            assert viser_url(server) == f"http://127.0.0.1:{server.get_port()}"
        finally:
            server.stop()
    for any_interface in ("0.0.0.0", "::"):
        url = served_url(any_interface, 8080)
        assert url.startswith("http://") and url.endswith(":8080")
        assert "0.0.0.0" not in url and "localhost" not in url and "[::]" not in url
    assert served_url("::1", 9, "https") == "https://[::1]:9"
