"""`spd view episode`: the debugger restores each recorded tick and shows cameras, contacts and plots."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib", reason="the episode debugger's plot needs the plot extra: spd-vr[plot]")


def test_scrubbing_restores_the_recorded_state_and_renders_the_cameras(jenga_episode, free_port):
    import viser

    from spd_vr._episode_view import EpisodeViewer

    _, path = jenga_episode
    server = viser.ViserServer(host="127.0.0.1", port=free_port, verbose=False)
    try:
        viewer = EpisodeViewer(server, path)
        ep = viewer.episode
        touching = np.flatnonzero(ep.contact.any(axis=1))
        k = int(touching[len(touching) // 2])
        viewer.slider.value = k  # what the scrubber does in the browser
        assert viewer.tick == k
        np.testing.assert_array_equal(viewer.scene.qpos_robot, ep.robot_q_rad()[k])
        _pts, hand_obj = viewer.contact_points()
        assert hand_obj.any(), "a tick with recorded hand contact shows a hand-object contact marker"
        images = [h.image for h in viewer.images]
        assert all(img.shape == (168, 224, 3) and img.std() > 5 for img in images)
        assert viewer.plot.image.std() > 5
        assert f"tick {k}" in viewer.info.content
        viewer.show(0)
        np.testing.assert_array_equal(viewer.scene.qpos_robot, ep.robot_q_rad()[0])
        viewer.close()
    finally:
        server.stop()


@pytest.mark.browser
def test_scrubbing_in_the_browser_updates_cameras_info_and_plot_cursor(
    browser, jenga_episode, free_port, tmp_path
):
    """The slider moved from the page (keyboard on Viser's slider), not set on the server: Viser runs the
    callback on its own thread, where the renderer's GL context must not be used directly."""
    import threading

    from spd_vr._episode_view import serve_episode

    _, path = jenga_episode
    ready, stop, box = threading.Event(), threading.Event(), {}

    def serve() -> None:
        box["viewer"] = serve_episode(path, port=free_port, ready=ready, stop=stop)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    page = browser.new_page(viewport={"width": 1000, "height": 900})
    try:
        assert ready.wait(120), "the episode viewer never came up"
        page.goto(f"http://127.0.0.1:{free_port}/", wait_until="load")
        page.get_by_text("tick 0 /").wait_for()
        page.screenshot(path=str(tmp_path / "episode_tick0.png"))
        page.get_by_role("slider").first.wait_for()
        page.evaluate("document.querySelector('[role=slider]').focus()")
        page.keyboard.press("End")  # the last tick, chosen in the browser
        page.get_by_text(f"tick {_n_ticks(path) - 1} /").wait_for()
        page.screenshot(path=str(tmp_path / "episode_last_tick.png"))
    finally:
        page.close()
        stop.set()
        thread.join(30)
    viewer = box["viewer"]
    last = viewer.episode.n_ticks - 1
    assert viewer.tick == last
    # The camera images and the plot are those of the last tick, not of tick 0.
    from spd_data import CpuRenderer

    renderer = CpuRenderer(viewer.scene.model)
    try:
        expected, _ = renderer.render_batch(viewer.episode.state[[0, last]])
    finally:
        renderer.close()
    for k, handle in enumerate(viewer.images):
        np.testing.assert_array_equal(handle.image, expected[1, k])
    moved = np.abs(expected[1].astype(int) - expected[0]).mean(axis=(1, 2, 3))
    assert moved.max() > 2.0, moved  # the two ticks look different: the check can tell them apart
    assert f"tick {last} /" in viewer.info.content
    assert viewer.plot_tick == last


def _n_ticks(path) -> int:
    from spd_data import read_sim_episode

    return read_sim_episode(path, allow_incomplete=True).n_ticks
