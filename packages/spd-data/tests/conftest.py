"""Shared fixtures: a scripted sim episode recorder and a real-episode fixture writer (real MuJoCo, real HDF5)."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MENAGERIE_ROOT", "/work/shared/menagerie")
os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported: headless OpenGL

import h5py
import mujoco
import numpy as np
import pytest

import spd_sim
from spd_data._schema import REAL_STREAMS

TASK_SAMPLE = {"scene": "robot_only", "task": "wave", "seed": 7, "params": {"amp_rad": 0.3}}


def scripted_command(i: int, home: np.ndarray, phase: float = 0.0) -> np.ndarray:
    """A smooth 56-D command trajectory around the home pose, tick i at 60 Hz."""
    t = i / 60.0
    q = home.copy()
    q[0:6] += 0.3 * np.sin(2 * np.pi * 0.5 * t + phase + np.arange(6))
    q[28:34] += 0.2 * np.sin(2 * np.pi * 0.7 * t + np.arange(6))
    q[6:28] += 0.4 * (1 + np.sin(2 * np.pi * 0.3 * t)) * 0.5
    q[34:56] += 0.3 * (1 + np.cos(2 * np.pi * 0.4 * t)) * 0.5
    return spd_sim.joints.clip_to_limits(q)


@pytest.fixture(scope="session")
def robot() -> mujoco.MjModel:
    return spd_sim.robot_model()


def build_robot_scene(task_sample: dict) -> mujoco.MjModel:
    """The test 'scene': the robot alone (spd_sim's scene registry is not used here)."""
    return spd_sim.robot_model()


def record_fn(model, path: Path, n_ticks: int = 120, **kw):
    return _recorder(model)(path, n_ticks, **kw)


@pytest.fixture
def record_sim_episode(robot):
    """Factory: record a scripted sim episode of n_ticks to path, with a checkpoint/revert in the middle."""
    return _recorder(robot)


def _recorder(robot):
    from spd_data import SimEpisodeWriter

    def record(
        path: Path,
        n_ticks: int = 120,
        *,
        revert_at: int | None = 60,
        contact_every: int = 0,
        t0_ns: int = 10**9,
    ):
        model = robot
        data = mujoco.MjData(model)
        data.qpos[spd_sim.joint_qpos_adr(model)] = spd_sim.home_qpos()
        data.ctrl[:56] = spd_sim.home_qpos()
        mujoco.mj_forward(model, data)
        home = spd_sim.home_qpos()
        checkpoint = None
        with SimEpisodeWriter(path, model, TASK_SAMPLE, versions={"spd_vr": "test"}) as w:
            for i in range(n_ticks):
                if i == 20:
                    checkpoint = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_INTEGRATION))
                    mujoco.mj_getState(model, data, checkpoint, mujoco.mjtState.mjSTATE_INTEGRATION)
                    w.event("checkpoint", t0_ns + i * 16_666_667)
                if revert_at is not None and i == revert_at:
                    mujoco.mj_setState(model, data, checkpoint, mujoco.mjtState.mjSTATE_INTEGRATION)
                    w.event("revert", t0_ns + i * 16_666_667, {"to_tick": 20})
                cmd = scripted_command(i, home)
                contact = (bool(contact_every and (i // contact_every) % 2), False)
                w.append(t0_ns + i * 16_666_667, cmd, data, contact)
                data.ctrl[:56] = cmd
                for _ in range(8):
                    mujoco.mj_step(model, data)
        return path

    return record


def write_real_stream(
    path: Path, stream: str, t_ns: np.ndarray, data: dict, *, version: int = 1, schema="spd.real_episode"
):
    """Write one stream file the way spd-hw's recorder does (plain h5py, no spd-data code)."""
    with h5py.File(path, "w") as f:
        f.attrs["schema"] = schema
        f.attrs["schema_version"] = version
        f.attrs["stream"] = stream
        f.attrs["rate_hz"] = REAL_STREAMS[stream].nominal_rate_hz
        f.create_dataset("t_ns", data=np.asarray(t_ns, dtype=np.int64), chunks=True)
        for name, value in data.items():
            if name == "jpeg":
                ds = f.create_dataset(name, shape=(len(value),), dtype=h5py.vlen_dtype(np.uint8))
                for i, v in enumerate(value):
                    ds[i] = v
            else:
                f.create_dataset(name, data=value, chunks=True)


def jpeg_frames(n: int, seed: int = 0, hw=(168, 224)) -> list[np.ndarray]:
    cv2 = pytest.importorskip("cv2", reason="real-camera JPEG frames need the jpeg extra: spd-data[jpeg]")

    rng = np.random.default_rng(seed)
    frames = []
    for i in range(n):
        img = np.zeros((*hw, 3), np.uint8)
        img[:] = (i * 5) % 255
        img[rng.integers(0, hw[0]), :] = 255
        frames.append(np.frombuffer(cv2.imencode(".jpg", img)[1].tobytes(), np.uint8))
    return frames


def make_real_episode_fn():
    """Factory: a real episode folder with all streams, jittered timestamps and staggered starts/ends."""
    import json

    def make(
        root: Path,
        episode_id: str = "real0",
        duration_s: float = 3.0,
        *,
        seed: int = 0,
        skip: tuple = (),
        complete=True,
        cameras=True,
    ):
        rng = np.random.default_rng(seed)
        ep = root / episode_id
        ep.mkdir(parents=True)
        (ep / "episode.json").write_text(
            json.dumps({"episode_id": episode_id, "scene": "kitchen", "task": "pour"})
        )
        base = 5_000_000_000
        for k, (stream, spec) in enumerate(REAL_STREAMS.items()):
            if stream in skip:
                continue
            start = base + int(k * 3e6)  # staggered starts: latest is the last stream
            period = 1e9 / spec.nominal_rate_hz
            n = int(duration_s * spec.nominal_rate_hz) - k % 3
            t = start + np.round(np.arange(n) * period + rng.uniform(0, 0.2 * period, n)).astype(np.int64)
            if spec.kind == "camera":
                if not cameras:
                    continue
                data = {"jpeg": jpeg_frames(n, seed + k)}
            elif spec.kind == "command":
                data = {"command": np.tile(spd_sim.home_qpos(), (n, 1)) + (t[:, None] - base) * 1e-10}
            else:
                width = 6 if spec.kind == "arm" else 22
                # joint value = time in seconds since base: lets tests check resampling exactly
                q = np.repeat(((t - base) * 1e-9)[:, None], width, axis=1)
                data = {"q_rad": q, "dq_rad_s": np.ones_like(q), "tau_nm": np.zeros_like(q)}
            write_real_stream(ep / f"{stream}.h5", stream, t, data)
        if complete:
            (ep / "COMPLETE").write_bytes(b"")
        return ep

    return make


@pytest.fixture
def make_real_episode():
    return make_real_episode_fn()


@pytest.fixture(scope="session")
def real_dataset(tmp_path_factory):
    """A training dataset of two 10 s real episodes (images at every step), built once per session."""
    from spd_data._training_format import build_training_dataset

    src = tmp_path_factory.mktemp("real_src")
    make = make_real_episode_fn()
    make(src, "real_a", duration_s=10.0, seed=1)
    make(src, "real_b", duration_s=6.0, seed=2)  # shorter than a 256-step window: padded
    out = tmp_path_factory.mktemp("real_ds")
    build_training_dataset(src, out)
    return out


@pytest.fixture(scope="session")
def sim_dataset(tmp_path_factory, robot):
    """A rendered training dataset of one 4 s sim episode with a free box on a table (images every 8th step)."""
    from spd_data._render import render_dataset
    from spd_data._training_format import TrainingFormatConfig, build_training_dataset

    src = tmp_path_factory.mktemp("sim_src")
    model = scene_with_objects()
    record_fn(model, src / "box.h5", n_ticks=240, revert_at=None, contact_every=30)
    out = tmp_path_factory.mktemp("sim_ds")
    build_training_dataset(src, out, TrainingFormatConfig(image_stride=8))
    render_dataset(out, lambda sample: scene_with_objects(), nworld=4, progress=False)
    return out


def scene_with_objects() -> mujoco.MjModel:
    """The robot, a table (world geom), a free box and a light: enough for masks of every kind."""
    spec = spd_sim.robot_spec()
    spec.worldbody.add_light(pos=[0.3, 0, 1.5], dir=[0, 0, -1])
    spec.worldbody.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.4, 0.6, 0.02],
        pos=[0.4, 0, -0.02],
        rgba=[0.6, 0.4, 0.2, 1],
    )
    box = spec.worldbody.add_body(name="box", pos=[0.42, 0.0, 0.03])
    box.add_freejoint()
    box.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.03, 0.03, 0.03], rgba=[0.2, 0.3, 0.9, 1])
    return spec.compile()


@pytest.fixture(scope="session")
def object_scene() -> mujoco.MjModel:
    return scene_with_objects()


@pytest.fixture(scope="session")
def scripted():
    """The scripted command function `(tick, home) -> (56,)`."""
    return scripted_command


@pytest.fixture(scope="module")
def make_real_episode_module():
    return make_real_episode_fn()
