"""The browser debugger for a recorded sim episode or rollout (`spd view episode PATH`), built on spd-sim's
`viser_view.SceneView` and spd-data's episode reader.

    serve_episode("runs/demo/report/rollouts/demo-policy_jenga_tower_extract_seed1000.h5", port=8080)

Rebuilds the episode's scene from its task sample (`spd_sim._tasks.reconstruct`), then, for the tick under
the timeline scrubber, restores the recorded state (`mj_setState`) and shows:

* the scene in 3D (SceneView: every body, the camera frustums), contact points as red markers (hand-object)
  and grey markers (other contacts);
* the three camera images rendered at 224x168 from that state (spd-data's CpuRenderer);
* a plot of commands against measured joint positions for a joint group, with a cursor at the tick;
* the tick, time, per-hand contact flags and operator events.

Threads: Viser runs GUI callbacks (the scrubber, the dropdown) on its own threads, and an OpenGL (EGL) context
belongs to the thread that made it, so the offscreen renderer lives on one render thread (`RenderThread`) that
creates it, renders every image and closes it; `show` hands it the state and waits for the images.

Play/pause steps the scrubber at the recording rate. Works the same for a demonstration (spd-vr, `spd script`)
and a policy rollout (`spd_vr._policy_rollout`, `spd deploy --record`), because both are sim episodes of
spd-data's schema. The joint plot needs the `plot` extra (matplotlib).
"""

from __future__ import annotations

import concurrent.futures
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from spd_sim import CAMERA_NAMES, joints

GROUPS = {
    "left arm": joints.LEFT_ARM,
    "right arm": joints.RIGHT_ARM,
    "left hand (first 8)": slice(joints.LEFT_HAND.start, joints.LEFT_HAND.start + 8),
    "right hand (first 8)": slice(joints.RIGHT_HAND.start, joints.RIGHT_HAND.start + 8),
}


class RenderThread:
    """One thread that owns an offscreen renderer: `make()` runs on it, every `call(fn)` runs `fn(renderer)`
    on it (the caller waits for the result), `close()` closes the renderer there and ends the thread."""

    def __init__(self, make: Callable[[], object]):
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        ready: concurrent.futures.Future = concurrent.futures.Future()
        self.thread = threading.Thread(
            target=self._run, args=(make, ready), name="spd-episode-render", daemon=True
        )
        self.thread.start()
        ready.result()  # the renderer's construction error, if any, surfaces here

    def _run(self, make: Callable[[], object], ready: concurrent.futures.Future) -> None:
        try:
            renderer = make()
        except BaseException as e:
            ready.set_exception(e)
            return
        ready.set_result(None)
        while True:
            fn, future = self._jobs.get()
            if fn is None:
                renderer.close()
                future.set_result(None)
                return
            try:
                future.set_result(fn(renderer))
            except BaseException as e:
                future.set_exception(e)

    def call(self, fn: Callable[[object], object]):
        future: concurrent.futures.Future = concurrent.futures.Future()
        self._jobs.put((fn, future))
        return future.result()

    def close(self) -> None:
        if self.thread.is_alive():
            self.call(None)  # type: ignore[arg-type]
            self.thread.join(timeout=10)


class EpisodeViewer:
    """State of one viewed episode: the scene rebuilt, the recorded rows, renderers; `show(tick)`."""

    def __init__(self, server, path: str | Path, render_cameras: bool = True):
        import json

        from spd_data import read_sim_episode
        from spd_sim import SceneView, contact_index, tasks

        self.server = server
        self.episode = read_sim_episode(path, allow_incomplete=True)
        if self.episode.n_ticks == 0:
            raise ValueError(f"{path}: the episode has no rows")
        self.scene = tasks.reconstruct(json.dumps(self.episode.task_sample))
        self.view = SceneView(server, self.scene.model)
        self.index = contact_index(self.scene)
        self.q = self.episode.robot_q_rad()
        self.t_s = (self.episode.t_ns - self.episode.t_ns[0]) * 1e-9
        self.renderer: RenderThread | None = None
        """Owns spd-data's `CpuRenderer` on its own thread (see module docstring)."""
        if render_cameras:
            from spd_data import CpuRenderer

            model = self.scene.model
            self.renderer = RenderThread(lambda: CpuRenderer(model))
        self._lock = threading.Lock()
        self.tick = -1
        self.plot_tick = -1
        """The tick the plot's cursor marks."""
        self._build_gui()

    def _build_gui(self) -> None:
        gui, ep = self.server.gui, self.episode
        sample = ep.task_sample
        gui.add_markdown(
            f"**{Path(ep.path).name}**: {sample.get('task')} (seed {sample.get('seed')}), {ep.n_ticks} ticks"
        )
        self.slider = gui.add_slider("tick", min=0, max=ep.n_ticks - 1, step=1, initial_value=0)
        self.playing = gui.add_checkbox("Play", initial_value=False)
        self.info = gui.add_markdown("")
        self.group = gui.add_dropdown("joints plotted", tuple(GROUPS), initial_value="right arm")
        blank = np.zeros((168, 224, 3), np.uint8)
        self.images = [gui.add_image(blank, label=name) for name in CAMERA_NAMES]
        self.plot = gui.add_image(np.zeros((240, 400, 3), np.uint8), label="command (dashed) vs measured")
        events = ", ".join(f"{e.kind}@{e.tick}" for e in ep.events) or "none"
        gui.add_markdown(f"events: {events}")

        @self.slider.on_update
        def _(_e) -> None:
            self.show(int(self.slider.value))

        @self.group.on_update
        def _(_e) -> None:
            self._plot(self.tick)

    def contact_points(self) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3) contact positions and (n,) bool: hand-object contact."""
        d = self.scene.data
        pts, hand_obj = [], []
        for c in range(d.ncon):
            con = d.contact[c]
            g1, g2 = con.geom1, con.geom2
            side = max(self.index.geom_side[g1], self.index.geom_side[g2])
            obj = max(self.index.geom_object[g1], self.index.geom_object[g2])
            pts.append(con.pos.copy())
            hand_obj.append(side >= 0 and obj >= 0)
        return np.array(pts).reshape(-1, 3), np.array(hand_obj, bool)

    def show(self, tick: int) -> None:
        ep = self.episode
        tick = int(np.clip(tick, 0, ep.n_ticks - 1))
        with self._lock:
            self.tick = tick
            state = ep.state[tick]
            self.scene.set_state(state)  # mj_setState + mj_forward: poses and contacts of that tick
            self.view.update(self.scene.data)
            pts, hand_obj = self.contact_points()
            colors = np.where(hand_obj[:, None], [[255, 40, 40]], [[150, 150, 150]]).astype(np.uint8)
            if len(pts) == 0:
                pts, colors = np.zeros((1, 3)), np.zeros((1, 3), np.uint8)
            self.server.scene.add_point_cloud(
                "/contacts", pts.astype(np.float32), colors, point_size=0.008, point_shape="circle"
            )
            if self.renderer is not None:
                rgb, _ = self.renderer.call(lambda r: r.render_batch(state[None]))
                for k, handle in enumerate(self.images):
                    handle.image = rgb[0, k]
            left, right = ep.contact[tick]
            self.info.content = (
                f"tick {tick} / {ep.n_ticks - 1}, t = {self.t_s[tick]:.2f} s; hand-object contact: "
                f"left {'yes' if left else 'no'}, right {'yes' if right else 'no'}; "
                f"{int(hand_obj.sum())} hand-object / {len(hand_obj)} contacts"
                + ("; reset row" if ep.reset[tick] else "")
            )
            self._plot(tick)

    def _plot(self, tick: int) -> None:
        if tick < 0:
            return
        from spd_vr._plot import pyplot

        plt = pyplot()
        sl = GROUPS[self.group.value]
        fig, ax = plt.subplots(figsize=(4.0, 2.4), dpi=100)
        for j in range(sl.start, sl.stop):
            (line,) = ax.plot(self.t_s, self.q[:, j], lw=1)
            ax.plot(self.t_s, self.episode.command[:, j], lw=1, ls="--", color=line.get_color())
        ax.axvline(self.t_s[tick], color="k", lw=0.8)
        ax.set_xlabel("t [s]", fontsize=7)
        ax.set_ylabel("[rad]", fontsize=7)
        ax.tick_params(labelsize=6)
        fig.tight_layout()
        fig.canvas.draw()
        img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        plt.close(fig)
        self.plot.image = img
        self.plot_tick = tick

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()


def serve_episode(
    path: str | Path,
    host: str = "127.0.0.1",
    port: int = 8080,
    duration_s: float | None = None,
    ready: threading.Event | None = None,
    stop: threading.Event | None = None,
    render_cameras: bool = True,
    announce: Callable[[str], None] | None = None,
) -> EpisodeViewer:
    """Serve the debugger for the episode at `path` until `duration_s`, `stop`, or Ctrl-C; `announce` gets
    the URL the server actually has (`spd_sim.viser_url`) once it serves."""
    import viser

    from spd_sim.rates import CONTROL_DT_S

    server = viser.ViserServer(host=host, port=port, verbose=False)
    server.scene.set_up_direction("+z")
    server.initial_camera.position = (1.25, 0.0, 0.75)
    server.initial_camera.look_at = (0.3, 0.0, 0.1)
    viewer = EpisodeViewer(server, path, render_cameras=render_cameras)
    viewer.show(0)
    if announce is not None:
        from spd_sim import viser_url

        announce(viser_url(server))
    if ready is not None:
        ready.set()
    t0 = time.monotonic()
    try:
        while (duration_s is None or time.monotonic() - t0 < duration_s) and not (stop and stop.is_set()):
            if viewer.playing.value:
                nxt = (viewer.tick + 2) % viewer.episode.n_ticks  # 30 fps: every other 60 Hz tick
                viewer.slider.value = nxt  # triggers show()
                time.sleep(2 * CONTROL_DT_S)
            else:
                time.sleep(0.05)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
        server.stop()
    return viewer
