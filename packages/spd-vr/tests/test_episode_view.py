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
