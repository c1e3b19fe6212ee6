"""The `--viser` debug view: the same sim in the browser (spd-sim's `SceneView`), with transform-control
gizmos that drive the wrists and a synthetic or recorded finger stream, no headset needed.

The gizmos start at the robot's wrist sites (MuJoCo world frame). Each tick of its own thread (60 Hz) the
view turns the gizmo poses into a HANDS frame in the WebXR frame (`hand_stream.message_from_wrists_world`)
and submits it as the "gizmos" input source, so the retargeter's clutch moves each robot wrist with its gizmo.

Only one source drives (`spd_vr._sim_loop`, "Input sources"): with a headset driving, the gizmo frames are
dropped; the "Hand control to the gizmos" button gives them control (and "Give control back to the headset"
returns it). The view shows which source drives now.
"""

from __future__ import annotations

import threading
import time
import types

import numpy as np

from spd_retarget import SyntheticOperator, mat_from_wxyz, wxyz_from_mat
from spd_sim import WRIST_SITES, SceneView, joints, viser_url
from spd_sim.rates import CONTROL_DT_S
from spd_vr._errors import InvalidConfigError
from spd_vr._hand_stream import RecordedHandStream, message_from_wrists_world
from spd_vr._sim_loop import SimLoop

HEADSET_SEQ_BASE = 1 << 30
"""Debug-view HANDS frames count from here, apart from a headset's."""
HAND_OVER_LABELS = {"gizmos": "Hand control to the gizmos", "headset": "Give control back to the headset"}
"""The hand-over button's label, by the source it hands control to."""


def _source_text(active: str | None, preferred: str) -> str:
    now = {"headset": "the headset", "gizmos": "the gizmos", None: "nobody (the robot holds)"}[active]
    rule = "gizmos (handed over)" if preferred == "gizmos" else "headset first, gizmos when no headset drives"
    return f"**Driving: {now}** ({rule})"


LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
"""The only addresses the debug view binds (it can move the robot and has no token check)."""


class ViserDebugView:
    """Viser server mirroring `sim`; `start()` runs its update thread, `stop()` ends it."""

    def __init__(
        self,
        sim: SimLoop,
        host: str = "127.0.0.1",
        port: int = 8080,
        hands: RecordedHandStream | None = None,
    ):
        if host not in LOCAL_HOSTS:
            raise InvalidConfigError(
                f"the Viser debug view drives the robot and Viser checks no token: it binds only to "
                f"{', '.join(LOCAL_HOSTS)}, not {host!r} (from another machine: ssh -L {port}:localhost:{port})"
            )
        import viser  # spd-vr depends on spd-sim[viz]

        self.sim = sim
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.scene.set_up_direction("+z")
        self.server.initial_camera.position = (-0.9, 0.0, 0.9)
        self.server.initial_camera.look_at = (0.35, 0.0, 0.05)
        self.recorded = hands
        self.operator = SyntheticOperator()
        self._lock = threading.Lock()
        self._snapshot: types.SimpleNamespace | None = None
        self._scene_gen = -1
        self._view: SceneView | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.drive = self.server.gui.add_checkbox("Drive wrists with gizmos", initial_value=True)
        self.fingers = self.server.gui.add_dropdown(
            "Fingers", ("synthetic", "recorded", "flat") if hands is not None else ("synthetic", "flat")
        )
        self.prompt = self.server.gui.add_markdown("")
        self.source_md = self.server.gui.add_markdown(_source_text(None, sim.preferred_source))
        """Which input source drives the robot now (updated by the view's thread)."""
        self.hand_over_button = self.server.gui.add_button(HAND_OVER_LABELS["gizmos"])

        @self.hand_over_button.on_click
        def _(_event) -> None:
            target = "headset" if self.sim.preferred_source == "gizmos" else "gizmos"
            self.sim.hand_over(target)
            self.hand_over_button.label = HAND_OVER_LABELS["headset" if target == "gizmos" else "gizmos"]

        self.gizmos: dict = {}
        """side -> Viser transform controls, (re)made at each new scene (MuJoCo world frame)."""
        self.frames_sent = 0
        sim.observers.append(self._observe)

    @property
    def url(self) -> str:
        """Where the view really is (Viser takes the next free port when the asked one is taken)."""
        return viser_url(self.server)

    def _observe(self, sim: SimLoop) -> None:
        """On the sim thread: copy what the view draws (cheap copies, no rendering here)."""
        d = sim.collection.scene.data
        model = sim.collection.scene.model
        site_ids = [model.site(WRIST_SITES[s]).id for s in joints.SIDES]
        snap = types.SimpleNamespace(
            scene_gen=sim.assets.scene_gen,
            model=model,
            prompt=sim.collection.scene.prompt,
            xpos=d.xpos.copy(),
            xquat=d.xquat.copy(),
            cam_xpos=d.cam_xpos.copy(),
            cam_xmat=d.cam_xmat.copy(),
            wrists={
                s: (d.site_xpos[i].copy(), d.site_xmat[i].reshape(3, 3).copy())
                for s, i in zip(joints.SIDES, site_ids, strict=True)
            },
        )
        with self._lock:
            self._snapshot = snap

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="spd-vr-viser", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self.server.stop()

    def _run(self) -> None:
        t0 = time.monotonic()
        seq = HEADSET_SEQ_BASE
        while not self._stop.is_set():
            with self._lock:
                snap = self._snapshot
            if snap is not None:
                if snap.scene_gen != self._scene_gen:  # new scene: new meshes, gizmos back on the wrists
                    self.server.scene.reset()
                    self.gizmos = {
                        side: self.server.scene.add_transform_controls(f"/gizmos/{side}", scale=0.12)
                        for side in joints.SIDES
                    }
                    self._view = SceneView(self.server, snap.model)
                    for side, (p, R) in snap.wrists.items():
                        self.gizmos[side].position = tuple(p)
                        self.gizmos[side].wxyz = tuple(wxyz_from_mat(R))
                    self.prompt.content = f"**{snap.prompt}**"
                    self._scene_gen = snap.scene_gen
                self._view.update(snap)
                if self.drive.value:
                    seq += 1
                    self.sim.submit_hands(self._hands_message(seq, time.monotonic() - t0), "gizmos")
                    self.frames_sent += 1
                text = _source_text(self.sim.active_source, self.sim.preferred_source)
                if text != self.source_md.content:
                    self.source_md.content = text
            self._stop.wait(CONTROL_DT_S)

    def _hands_message(self, seq: int, t_s: float):
        wrists = {
            side: (np.array(g.position, dtype=np.float64), mat_from_wxyz(np.array(g.wxyz, dtype=np.float64)))
            for side, g in self.gizmos.items()
        }
        mode = self.fingers.value
        if mode == "recorded" and self.recorded is not None:
            from spd_retarget import keypoints_in_palm

            msg = self.recorded.message_at(0, t_s)
            palm = {}
            for side in joints.SIDES:
                k = msg.keypoints_m(side)
                palm[side] = (
                    keypoints_in_palm(k, side) if k is not None else self.operator.hand_palm(side, 0.0)
                )
        elif mode == "flat":
            palm = {side: self.operator.hand_palm(side, 0.0) for side in joints.SIDES}
        else:
            palm = {side: self.operator.hand_palm(side, t_s) for side in joints.SIDES}
        return message_from_wrists_world(seq, t_s, wrists, palm, self.sim.config.placement)
