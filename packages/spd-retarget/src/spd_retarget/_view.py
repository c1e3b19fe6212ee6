"""Debug view (Viser): operator keypoints, fingertip targets and the robot's arm + hand solution, live.

    serve_retarget_view(host="127.0.0.1", port=8080, *, config=RetargeterConfig(), calibrations=None,
                        operator=None, duration_s=None, max_ticks=None, ready=None, stop=None) -> int

`spd view retarget` calls it. The hand stream is `operator` (anything with `sample(t_s) -> {side:
OperatorSample}`, e.g. a recording player), the synthetic operator by default. Each 60 Hz tick runs
`Retargeter.tick` and draws, in the robot world:
    * the robot (every body as a mesh, via `spd_sim._viser_view.SceneView`) at the 56-D solution;
    * the operator's 25 keypoints and bones per hand, drawn in the robot palm frame 12 cm above the robot
      hand (so the operator's pose and the robot's can be compared side by side);
    * the five fingertip targets (red) on the robot hand and the wrist targets (axes).
GUI: clutch checkbox (engaged by default), pause. Returns the number of ticks run. viser is imported here
only (it is not a dependency of the library core); `ready`/`stop` are event-like objects (`.set()`,
`.is_set()`), e.g. `threading.Event`, for callers that run the view in the background.
"""

from __future__ import annotations

import time
from collections.abc import Mapping

import mujoco
import numpy as np

from spd_retarget._errors import MissingDependencyError
from spd_retarget._hand_calibration import HandCalibration
from spd_retarget._keypoints import keypoints_in_palm
from spd_retarget._retargeter import HandInput, Retargeter, RetargeterConfig
from spd_retarget._synthetic_hand import SyntheticOperator
from spd_sim import WRIST_SITES, joint_qpos_adr, joints, robot_model
from spd_sim.rates import CONTROL_DT_S

_BONES = [(0, 1), (1, 2), (2, 3), (3, 4)] + [
    (a, b)
    for base in (5, 10, 15, 20)
    for a, b in (
        (0, base),
        (base, base + 1),
        (base + 1, base + 2),
        (base + 2, base + 3),
        (base + 3, base + 4),
    )
]
_ABOVE_M = 0.12


def _import_viser():
    try:
        import viser
    except ImportError as e:
        raise MissingDependencyError("viser", "viz", "the retarget view") from e
    return viser


def serve_retarget_view(
    host: str = "127.0.0.1",
    port: int = 8080,
    *,
    config: RetargeterConfig = RetargeterConfig(),
    calibrations: Mapping[str, HandCalibration] | None = None,
    operator=None,
    duration_s: float | None = None,
    max_ticks: int | None = None,
    ready=None,
    stop=None,
) -> int:
    viser = _import_viser()
    from spd_sim import SceneView

    operator = SyntheticOperator() if operator is None else operator
    retargeter = Retargeter(config, calibrations)
    model = robot_model(config.robot)
    data = mujoco.MjData(model)
    qpos_adr = joint_qpos_adr(model)
    wrist_ids = {s: model.site(WRIST_SITES[s]).id for s in joints.SIDES}

    server = viser.ViserServer(host=host, port=port, verbose=False)
    server.scene.set_up_direction("+z")
    server.initial_camera.position = (1.1, 0.0, 0.7)
    server.initial_camera.look_at = (0.2, 0.0, 0.2)
    robot_view = SceneView(server, model, root="/robot", show_cameras=False)
    clutch = server.gui.add_checkbox("Clutch engaged", initial_value=True)
    paused = server.gui.add_checkbox("Pause", initial_value=False)
    timing = server.gui.add_markdown("tick: -")
    handles = {}
    for s in joints.SIDES:
        handles[s] = {
            "keypoints": server.scene.add_point_cloud(
                f"/operator/{s}/keypoints", points=np.zeros((25, 3)), colors=(40, 160, 255), point_size=0.006
            ),
            "bones": server.scene.add_line_segments(
                f"/operator/{s}/bones",
                points=np.zeros((len(_BONES), 2, 3)),
                colors=(40, 160, 255),
                thickness=0.002,
            ),
            "tips": server.scene.add_point_cloud(
                f"/targets/{s}/fingertips", points=np.zeros((5, 3)), colors=(255, 40, 40), point_size=0.008
            ),
            "wrist": server.scene.add_frame(f"/targets/{s}/wrist", axes_length=0.05, axes_radius=0.003),
        }
    if ready is not None:
        ready.set()
    ticks = 0
    t_start = time.monotonic()
    next_tick = t_start
    sim_t = 0.0
    try:
        while not (stop is not None and stop.is_set()):
            if duration_s is not None and time.monotonic() - t_start >= duration_s:
                break
            if max_ticks is not None and ticks >= max_ticks:
                break
            if not paused.value:
                samples = operator.sample(sim_t)
                inputs = {
                    s: HandInput(v.wrist_position_m, v.wrist_quat_xyzw, v.keypoints_m)
                    for s, v in samples.items()
                }
                out = retargeter.tick(inputs, bool(clutch.value))
                sim_t += CONTROL_DT_S
                data.qpos[qpos_adr] = out.q_rad
                mujoco.mj_kinematics(model, data)
                with server.atomic():
                    robot_view.update(data)
                    for s in joints.SIDES:
                        p_w = data.site_xpos[wrist_ids[s]]
                        R_w = data.site_xmat[wrist_ids[s]].reshape(3, 3)
                        h = handles[s]
                        tips = out.status.fingertip_targets_m[s]
                        if tips is not None:
                            h["tips"].points = (tips @ R_w.T + p_w).astype(np.float32)
                        if s in samples and samples[s].keypoints_m is not None:
                            k_palm = keypoints_in_palm(samples[s].keypoints_m, s, config.keypoint_convention)
                            k_w = k_palm @ R_w.T + p_w + np.array([0.0, 0.0, _ABOVE_M])
                            h["keypoints"].points = k_w.astype(np.float32)
                            h["bones"].points = np.stack(
                                [k_w[[a for a, _ in _BONES]], k_w[[b for _, b in _BONES]]], axis=1
                            ).astype(np.float32)
                        p_t, q_t = out.status.wrist_targets[s]
                        h["wrist"].position = p_t
                        h["wrist"].wxyz = q_t
                tm = out.status.timings_ms
                timing.content = (
                    f"tick {tm['total_ms']:.2f} ms (wrists {tm['wrist_ik_ms']:.2f}, hands "
                    f"{tm['hand_ik_ms']:.2f}); lost: {out.status.tracking_lost}"
                )
                ticks += 1
            next_tick += CONTROL_DT_S
            delay = next_tick - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_tick = time.monotonic()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return ticks
