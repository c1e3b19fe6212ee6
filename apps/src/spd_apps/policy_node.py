"""The policy as spd-hw's command source: robot observations in, 56-D joint commands out at 60 Hz.

spd-hw starts this process in the leader's place (`spd_hw._command_source.CommandSource` with entry
`"spd_apps.policy_node:run_policy_node"`). It subscribes to the arm and hand states and the three camera
JPEG streams (`params["inputs"]`, topic -> publisher, given by spd-hw) and, at 60 Hz:

    every tick       poll the subscriptions (latest value wins); if an arm or hand state is older than
                     `state_timeout_s` or a camera frame older than `camera_timeout_s`, publish nothing
                     (the arms' watchdogs then take them safe, as for a dead leader)
    every tick       `spd_sim.ClosedLoop.tick(q, images)`, the one policy step the sim rollout uses too:
                       q = measured joints (56,) [rad] (arm + hand states, `spd_sim.joints` order)
                       images = the cameras decoded with OpenCV to (K, 168, 224, 3) RGB when the loop
                       `needs_images()` (the policy's image steps)
                       every 2nd tick a 30 Hz step: policy -> queued action chunk -> spd-hw's
                       `JointSpeedClamp` (joint limits, joint speed over 1/30 s)
    every tick       publish `command`: the loop's linear interpolation from the previous policy command to
                     the new one over the two 60 Hz ticks (so each 60 Hz step is within the speed clamp, too)

The first policy step starts from the measured pose (prev_action = q), so commands never jump. The policy
is a local checkpoint (spd-policy's `PolicyRuntime`, the rolling-KV-cache engine) or a `spd serve` server
(spd-policy's `RemotePolicy`); `open_policy` picks one, for `spd deploy`/`eval`/`serve` too.
Stats (`<run_dir>/<name>.stats.json`): commands, policy steps, image steps, stale ticks, clamped fraction.
"""

from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np

from spd_hw import JointSpeedClamp
from spd_sim import CAMERA_NAMES, D405, ClosedLoop, joints
from spd_sim.rates import CONTROL_HZ

_log = logging.getLogger(__name__)

ENTRY = "spd_apps.policy_node:run_policy_node"
"""This process's entry for `spd_hw._command_source.CommandSource`."""
IMAGE_HW = (D405.height_px, D405.width_px)
"""(H, W) [px] of the policy's camera images unless its config says otherwise: spd-sim's D405 (168, 224)."""


@dataclasses.dataclass
class PolicyNodeConfig:
    """The process params (JSON in spd-hw's graph file); `inputs` is filled in by spd-hw."""

    checkpoint: str | None = None
    """Run folder or checkpoint step folder (or give `server`)."""
    server: str | None = None
    """ws://HOST:PORT of `spd serve` instead of a checkpoint."""
    token: str | None = None
    device: str = "cpu"
    norm_stats: str | None = None
    arm_speed_rad_s: float = 2.0
    hand_speed_rad_s: float = 6.0
    state_timeout_s: float = 0.25
    """Arm/hand states older than this: no command (the followers publish at 120 Hz)."""
    camera_timeout_s: float = 1.0
    """Camera frames older than this: no command (cameras run at 30 fps; sim cameras on a CPU box slower)."""
    rate_hz: float = CONTROL_HZ
    inputs: dict = dataclasses.field(default_factory=dict)
    """topic -> publisher of the observation streams (`spd_hw._command_source.observation_publishers`)."""


def decode_rgb(jpeg: np.ndarray, image_hw: tuple[int, int] = IMAGE_HW) -> np.ndarray:
    """JPEG bytes (n,) uint8 -> (H, W, 3) RGB uint8 at `image_hw`, resized with OpenCV when needed."""
    import cv2

    bgr = cv2.imdecode(np.asarray(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError("camera frame is not a decodable JPEG")
    h, w = image_hw
    if bgr.shape[:2] != (h, w):
        bgr = cv2.resize(bgr, (w, h), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(bgr[..., ::-1])


def load_local_policy(checkpoint, *, device: str = "cpu", norm_stats=None):
    """spd-policy's `PolicyRuntime` of a checkpoint, normalising with the statistics the checkpoint carries.

    `norm_stats`: a training dataset's `stats.json` (or its folder) to use instead, symmetrised as spd-data's
    loader does. Runs trained before checkpoints carried their statistics read the run folder's
    `norm_stats.json` (the dataset's `stats.json`, which `spd train` used to copy there) the same way.
    """
    from spd_data import loader_norm_stats
    from spd_policy import NORM_STATS_JSON, Normalization, PolicyRuntime, resolve_checkpoint

    folder = resolve_checkpoint(checkpoint)
    if norm_stats is None and not (folder / NORM_STATS_JSON).is_file():
        run_dir = folder.parent.parent if folder.parent.name == "checkpoints" else folder
        norm_stats = run_dir / NORM_STATS_JSON
        if not norm_stats.is_file():
            raise FileNotFoundError(
                f"{folder}: no normalisation statistics for this policy (train it with `spd train --dataset`, "
                "whose checkpoints carry them, or pass --norm-stats DATASET/stats.json)"
            )
    norm = None if norm_stats is None else Normalization.from_json(loader_norm_stats(norm_stats).to_json())
    return PolicyRuntime.load(folder, device=device, norm=norm)


def open_policy(
    checkpoint=None, server: str | None = None, *, token=None, device: str = "cpu", norm_stats=None
):
    """A local checkpoint (`load_local_policy`) or a `spd serve` client: exactly one of the two."""
    if (checkpoint is None) == (server is None):
        raise ValueError("give a checkpoint or a server ws://HOST:PORT (one of them)")
    if server is not None:
        from spd_policy import RemotePolicy

        return RemotePolicy(server, token=token)
    return load_local_policy(checkpoint, device=device, norm_stats=norm_stats)


def load_policy(config: PolicyNodeConfig):
    return open_policy(
        config.checkpoint,
        config.server,
        token=config.token,
        device=config.device,
        norm_stats=config.norm_stats,
    )


def run_policy_node(name: str, params: dict, graph) -> int:
    """spd-hw process entry (`run(name, params, graph)`): see the module docstring."""
    from spd_hw import ArmState, CameraFrame, HandState, JointCommand, Node

    config = PolicyNodeConfig(**params)
    node = Node(name, graph.run_dir)
    node.install_signal_handlers()
    node.bind()
    states = []  # (subscription, topic, class, slice of the 56-D vector)
    for side in joints.SIDES:
        for topic, cls, sl in (
            (ArmState.topic(side), ArmState, joints.arm_slice(side)),
            (HandState.topic(side), HandState, joints.hand_slice(side)),
        ):
            if topic not in config.inputs:
                raise ValueError(f"policy node: no publisher of {topic!r} in inputs {sorted(config.inputs)}")
            states.append((node.subscribe(config.inputs[topic], [topic]), topic, cls, sl))
    policy = load_policy(config)
    camera_names = tuple(getattr(getattr(policy, "cfg", None), "camera_names", CAMERA_NAMES))
    image_hw = tuple(getattr(getattr(policy, "cfg", None), "image_hw", IMAGE_HW))
    cameras = []
    for cam in camera_names:
        topic = CameraFrame.topic(cam)
        if topic not in config.inputs:
            raise ValueError(
                f"policy node: the policy needs camera {cam!r}; inputs are {sorted(config.inputs)}"
            )
        cameras.append((node.subscribe(config.inputs[topic], [topic]), topic))
    loop = ClosedLoop(policy, JointSpeedClamp(config.arm_speed_rad_s, config.hand_speed_rad_s))
    state_timeout_ns = int(config.state_timeout_s * 1e9)
    camera_timeout_ns = int(config.camera_timeout_s * 1e9)
    counts = {"commands": 0, "stale": 0, "waiting_for": ""}
    q = np.zeros(joints.NUM_JOINTS)

    def tick() -> None:
        now = time.monotonic_ns()
        missing = []
        for sub, topic, cls, sl in states:
            sub.poll()
            got = sub.get(topic, cls)
            if got is None or now - got[1] > state_timeout_ns:
                missing.append(topic)
            else:
                q[sl] = got[0].q_rad
        frames = []
        for sub, topic in cameras:
            sub.poll()
            got = sub.get(topic, CameraFrame)
            if got is None or now - got[1] > camera_timeout_ns:
                missing.append(topic)
            else:
                frames.append(got[0].jpeg)
        if missing:
            counts["stale"] += 1
            counts["waiting_for"] = ",".join(missing)
            return
        counts["waiting_for"] = ""
        images = None
        if loop.needs_images():
            images = np.stack([decode_rgb(j, image_hw) for j in frames])
        command = loop.tick(q.copy(), images)
        node.publish_msg(JointCommand(q_rad=command))
        counts["commands"] += 1

    def stats() -> dict:
        return {**counts, **loop.counts, "clamped_fraction": loop.clamped_fraction}

    node.stats_hook = stats
    node.spin(config.rate_hz, tick)
    node.close()
    return 0
