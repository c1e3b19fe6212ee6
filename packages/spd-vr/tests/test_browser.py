"""The WebXR client in a real headless Chromium with IWER (Meta Quest 3, hand tracking): the page loads,
enters the emulated immersive session, renders, and its emulated hand poses move the robot in the server.

IWER is the npm package installed in client/node_modules (`npm ci` in client/, as .ci/run does); the test
injects its built bundle before the page's own code runs, so the page itself knows nothing of IWER.
"""

import io
import os
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image  # via viser -> imageio

from spd_sim import WRIST_SITES

IWER_BUNDLE = (
    Path(__file__).resolve().parents[1] / "client" / "node_modules" / "iwer" / "build" / "iwer.min.js"
)

INSTALL_IWER = """
;(() => {
  const device = new IWER.XRDevice(IWER.metaQuest3);
  device.installRuntime({ forceInstall: true });  // Chromium has a native navigator.xr
  device.primaryInputMode = 'hand';
  window.__iwer = device;
})();
"""

pytestmark = pytest.mark.browser


@pytest.fixture
def iwer_script() -> str:
    if not IWER_BUNDLE.exists():
        if os.environ.get("CI"):
            pytest.fail(
                "client/node_modules is missing: .ci/run should have run `npm ci` in packages/spd-vr/client"
            )
        pytest.skip("run `npm ci` in packages/spd-vr/client for the IWER bundle")
    return IWER_BUNDLE.read_text() + INSTALL_IWER


def _drawn_fraction(png: bytes) -> float:
    """Share of pixels that differ from the page's clear colour (0x202428)."""
    pixels = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int32)
    return float((np.abs(pixels - np.array([0x20, 0x24, 0x28])).sum(axis=2) > 30).mean())


def _state(page) -> dict:
    return page.evaluate("(() => { const s = {...window.spdVr.state}; delete s.scene; return s; })()")


def test_page_enters_the_emulated_immersive_session_and_its_hands_drive_the_robot(
    browser, make_server, iwer_script
):
    server = make_server(record=False)
    page = browser.new_page(viewport={"width": 800, "height": 450})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.add_init_script(iwer_script)
    page.goto(server.url)
    page.wait_for_function(
        "window.spdVr && window.spdVr.state.scene && "
        "window.spdVr.state.meshesReceived === window.spdVr.state.bodies && window.spdVr.state.posesReceived > 5",
    )
    page.wait_for_selector("#enter-vr:not([disabled])")
    page.click("#enter-vr")  # a real click: requestSession needs user activation
    page.wait_for_function(
        "window.spdVr.state.xrSession && window.spdVr.state.xrFrames > 10 && window.spdVr.state.handsSent > 10",
    )
    s = _state(page)
    assert s["lastHandFlags"] == 7  # head + both hands, 25 joints each
    assert s["rendered"] > 10 and s["canDrive"] and not errors
    page.evaluate("window.__iwer.quaternion.set(-0.3827, 0, 0, 0.9239)")  # look 45 degrees down
    n = s["rendered"]
    page.wait_for_function(f"window.spdVr.state.rendered > {n + 10}")
    assert _drawn_fraction(page.screenshot()) > 0.2  # the XR views show the table and the robot

    deadline = time.monotonic() + 30
    while server.hands_received < 10:  # frames from the emulated hands reach the retargeter
        assert time.monotonic() < deadline
        time.sleep(0.05)
    time.sleep(0.5)
    q0 = server.sim.last_command.copy()
    scene = server.sim.collection.scene
    p0 = scene.data.site_xpos[scene.model.site(WRIST_SITES["right"]).id].copy()
    for i in range(40):  # raise and push the emulated right hand: 12 cm up, 12 cm forward
        page.evaluate(f"window.__iwer.hands.right.position.set(0.25, 1.5 + {i * 0.003}, -0.4 - {i * 0.003})")
        time.sleep(0.03)
    deadline = time.monotonic() + 30
    while np.abs(server.sim.last_command[28:34] - q0[28:34]).max() < 0.05:
        assert time.monotonic() < deadline, "the emulated hand never moved the right arm's targets"
        time.sleep(0.05)
    np.testing.assert_allclose(server.sim.last_command[0:6], q0[0:6], atol=0.02)  # left arm held still
    # XR up (+y) and forward (-z) is world up (+z) and forward (+x): the robot's right wrist follows.
    scene = server.sim.collection.scene
    site = scene.model.site(WRIST_SITES["right"]).id
    deadline = time.monotonic() + 30
    while True:
        moved = scene.data.site_xpos[site] - p0
        if moved[0] > 0.04 and moved[2] > 0.04:
            break
        assert time.monotonic() < deadline, f"right wrist moved {moved} m"
        time.sleep(0.05)
    assert not server.rejected and not errors
    page.close()


def test_desktop_fallback_renders_the_scene_read_only(browser, make_server):
    server = make_server(record=False)
    page = browser.new_page(viewport={"width": 640, "height": 400})
    page.goto(f"http://127.0.0.1:{server.port}/")  # no token: a desktop viewer
    page.wait_for_function(
        "window.spdVr && window.spdVr.state.scene && window.spdVr.state.posesReceived > 5 && "
        "window.spdVr.state.rendered > 5",
    )
    s = _state(page)
    assert not s["canDrive"] and not s["xrSession"] and s["handsSent"] == 0
    assert "view only" in page.evaluate("document.getElementById('info').textContent")
    assert (
        page.evaluate("document.getElementById('prompt').textContent") == server.sim.collection.scene.prompt
    )
    assert _drawn_fraction(page.screenshot()) > 0.2  # the table, robot and floor cover much of the view
    page.keyboard.press("2")  # pedal key: refused for a view-only page
    deadline = time.monotonic() + 20
    while server.rejected["unauthorized"] < 1:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    assert not server.sim.collection.paused
    page.close()


def test_page_reconnects_and_reloads_the_scene_after_a_server_restart(browser, retargeter, free_port):
    from spd_vr import Collection, CollectionConfig, ServerConfig, SimLoop, SimServer

    def serve() -> SimServer:
        collection = Collection(CollectionConfig(scene="jenga", out_dir=None, seed=7))
        server = SimServer(SimLoop(collection, retargeter), ServerConfig(port=free_port, token="t"))
        server.start()
        return server

    server = serve()
    page = browser.new_page(viewport={"width": 320, "height": 200})
    try:
        page.goto(server.url)
        page.wait_for_function("window.spdVr && window.spdVr.state.posesReceived > 5")
        server.stop()
        page.wait_for_function("!window.spdVr.state.connected")
        server = serve()
        page.wait_for_function(
            "window.spdVr.state.connections === 2 && window.spdVr.state.connected && "
            "window.spdVr.state.meshesReceived === window.spdVr.state.bodies && window.spdVr.state.posesReceived > 5",
        )
    finally:
        page.close()
        server.stop()


def _wait(predicate, what: str, timeout_s: float = 180.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


def test_with_a_headset_driving_the_debug_view_gizmos_do_not_until_handed_over(
    browser, make_server, iwer_script, free_port, tmp_path
):
    from spd_vr._debug_view import HAND_OVER_LABELS, HEADSET_SEQ_BASE, ViserDebugView

    server = make_server(record=False)
    debug = ViserDebugView(server.sim, port=free_port)
    debug.start()
    page = browser.new_page(viewport={"width": 480, "height": 270})
    viser_page = browser.new_page(viewport={"width": 900, "height": 600})
    try:
        _wait(lambda: debug.frames_sent > 10, "the debug view never sent gizmo frames")
        _wait(lambda: server.sim.active_source == "gizmos", "no headset: the gizmos should drive")
        page.add_init_script(iwer_script)
        page.goto(server.url)
        page.wait_for_selector("#enter-vr:not([disabled])")
        page.click("#enter-vr")
        page.wait_for_function("window.spdVr.state.handsSent > 10")
        _wait(lambda: server.sim.active_source == "headset", "the headset never took control")
        # Gizmo frames keep coming (60 Hz) but none is applied while the headset drives.
        sent, dropped = debug.frames_sent, server.sim.frames_dropped["gizmos"]
        seqs = set()
        while debug.frames_sent < sent + 30:
            seqs.add(server.sim.hand_seq_applied)
            assert server.sim.active_source == "headset"
            time.sleep(0.01)
        assert max(seqs) < HEADSET_SEQ_BASE, "a gizmo frame drove the robot while the headset did"
        assert server.sim.frames_dropped["gizmos"] > dropped
        # The headset's 12 cm move reaches the wrist undisturbed by the gizmos.
        scene = server.sim.collection.scene
        site = scene.model.site(WRIST_SITES["right"]).id
        p0 = scene.data.site_xpos[site].copy()
        for i in range(40):
            page.evaluate(f"window.__iwer.hands.right.position.set(0.25, 1.5 + {i * 0.003}, -0.4)")
            time.sleep(0.03)
        _wait(lambda: scene.data.site_xpos[site][2] - p0[2] > 0.08, "the wrist did not follow the headset")
        # The debug view (in the browser) says who drives; its button hands control to the gizmos.
        viser_page.goto(f"http://127.0.0.1:{free_port}/", wait_until="load")
        viser_page.get_by_text("Driving: the headset").wait_for()
        viser_page.screenshot(path=str(tmp_path / "debug_view_headset.png"))
        viser_page.get_by_role("button", name=HAND_OVER_LABELS["gizmos"]).click(force=True)
        _wait(
            lambda: server.sim.active_source == "gizmos",
            "the hand-over button did not give the gizmos control",
        )
        _wait(
            lambda: server.sim.hand_seq_applied >= HEADSET_SEQ_BASE, "no gizmo frame applied after hand-over"
        )
        viser_page.get_by_text("Driving: the gizmos").wait_for()
        viser_page.screenshot(path=str(tmp_path / "debug_view_gizmos.png"))
        viser_page.get_by_role("button", name=HAND_OVER_LABELS["headset"]).click(force=True)
        _wait(lambda: server.sim.active_source == "headset", "control did not go back to the headset")
        page.screenshot(path=str(tmp_path / "headset.png"))
    finally:
        page.close()
        viser_page.close()
        debug.stop()
