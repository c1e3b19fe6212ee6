"""`spd calibrate` round trip with emulated hands: a stand-in headset connects to the VR server, follows the
prompts it is shown (the cues), and streams a synthetic hand whose fingertips carry a known affine
distortion; the command fits, reports residuals in mm and writes the operator file, which `spd collect`'s
loader then reads. An operator who holds the wrong poses gets a rejected fit and no file."""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time

import numpy as np
import pytest

from spd_retarget import (
    FINGERTIP_KEYPOINTS,
    POSE_PROMPTS,
    SyntheticOperator,
    load_operator_calibration,
    nominal_calibration,
    palm_to_world,
    pose_keypoints_palm,
    wxyz_from_mat,
    wxyz_to_xyzw,
)
from spd_vr import HandsMessage

TOKEN = "calibration-test-token"
FAST = ["--settle-s", "0.2", "--hold-s", "0.3", "--min-frames", "5", "--timeout-s", "120"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _distortion():
    """A known per-digit affine map of this operator's fingertips (D (5, 3, 3), e (5, 3) [m])."""
    rng = np.random.default_rng(11)
    D = np.array([np.eye(3) * rng.uniform(0.9, 1.12) + rng.normal(scale=0.04, size=(3, 3)) for _ in range(5)])
    return D, rng.normal(scale=0.006, size=(5, 3))


class EmulatedHeadset(threading.Thread):
    """Connects (retrying until the server is up), reads the prompt cues, streams HANDS frames of the
    prompted pose at about 60 Hz. `wrong_pose` maps a prompted pose to the one this operator holds."""

    def __init__(self, port: int, D, e, wrong_pose: dict[str, str] | None = None):
        super().__init__(daemon=True)
        self.url = f"ws://127.0.0.1:{port}/ws?token={TOKEN}"
        self.D, self.e, self.wrong_pose = D, e, wrong_pose or {}
        self.pose = "flat"
        self.prompts: list[str] = []
        self.stop = threading.Event()
        self.wrists = {side: SyntheticOperator().wrist_pose(side, 0.0) for side in ("left", "right")}

    def frame(self, seq: int) -> bytes:
        joints = {}
        for side, (p, R) in self.wrists.items():
            k = pose_keypoints_palm(self.wrong_pose.get(self.pose, self.pose), side)
            tips = k[list(FINGERTIP_KEYPOINTS)]
            k[list(FINGERTIP_KEYPOINTS)] = np.einsum("dij,dj->di", self.D, tips) + self.e
            quat = wxyz_to_xyzw(wxyz_from_mat(R))
            joints[side] = np.hstack([palm_to_world(k, p, R), np.tile(quat, (25, 1))]).astype(np.float32)
        head = np.array([0.0, 1.6, 0.0, 0.0, 0.0, 0.0, 1.0], dtype=np.float32)
        return HandsMessage(seq, 1e3 * time.monotonic(), head, joints).encode()

    def run(self) -> None:
        from websockets.exceptions import ConnectionClosed
        from websockets.sync.client import connect

        while not self.stop.is_set():
            try:
                ws = connect(self.url, compression=None, max_size=None, open_timeout=5)
                break
            except OSError:
                time.sleep(0.2)
        else:
            return
        seq = 0
        with contextlib.closing(ws):
            while not self.stop.is_set():
                with contextlib.suppress(TimeoutError):
                    while True:
                        try:
                            msg = ws.recv(timeout=0)
                        except ConnectionClosed:  # the command finished and stopped its server
                            return
                        if isinstance(msg, str) and (cue := json.loads(msg)).get("type") == "cue":
                            self.prompts.append(cue["text"])
                            self.pose = next(
                                (p for p, t in POSE_PROMPTS.items() if t in cue["text"]), self.pose
                            )
                seq += 1
                try:
                    ws.send(self.frame(seq))
                except ConnectionClosed:
                    return
                time.sleep(1 / 60)


def _calibrate(tmp_path, headset_kwargs, extra=()):
    from spd_apps import cli

    port = _free_port()
    D, e = _distortion()
    headset = EmulatedHeadset(port, D, e, **headset_kwargs)
    headset.start()
    try:
        rc = cli.main(
            [
                "calibrate",
                "--operator",
                "ana",
                "--operators-dir",
                str(tmp_path),
                "--port",
                str(port),
                "--token",
                TOKEN,
            ]
            + FAST
            + list(extra)
        )
    finally:
        headset.stop.set()
        headset.join(timeout=10)
    return rc, headset, D, e


def test_spd_calibrate_recovers_a_known_distortion_and_writes_the_operator_file(tmp_path, capsys):
    rc, headset, D, e = _calibrate(tmp_path, {})
    out = capsys.readouterr().out
    assert rc == 0, out
    assert any(p.startswith("Pose 7 of 7") for p in headset.prompts)  # the prompts reached the headset
    assert "Pose 1 of 7: Hold both hands flat" in out and "right hand RMS residual [mm]: thumb" in out
    cal = load_operator_calibration("ana", tmp_path)
    assert f"wrote {cal.path} (version 1, sha256 {cal.sha256[:12]}" in out
    assert cal.source == "webxr" and cal.max_residual_mm < 10.0
    for side in ("left", "right"):  # the operator's fingertips land where the nominal hand's do
        nominal = nominal_calibration(side)
        for pose in POSE_PROMPTS:
            tips = pose_keypoints_palm(pose, side)[list(FINGERTIP_KEYPOINTS)]
            op_tips = np.einsum("dij,dj->di", D, tips) + e
            assert np.abs(cal.hands[side].apply(op_tips) - nominal.apply(tips)).max() < 4e-3, (side, pose)


def test_spd_calibrate_rejects_a_fit_of_the_wrong_poses_and_writes_nothing(tmp_path, capsys):
    rc, _, _, _ = _calibrate(
        tmp_path, {"wrong_pose": {"fist": "spread", "spread": "fist", "pinch_ring": "flat"}}
    )
    assert rc == 1
    err = capsys.readouterr().err
    assert "fit rejected: worst digit" in err and "nothing written" in err
    assert not (tmp_path / "ana.json").exists()


def test_the_nominal_name_cannot_be_calibrated(tmp_path, capsys):
    from spd_apps import cli

    assert cli.main(["calibrate", "--operator", "nominal", "--operators-dir", str(tmp_path)]) == 2
    assert "names the nominal map" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["calibrate"])
def test_help_explains_the_routine(name, capsys):
    from spd_apps import cli

    with pytest.raises(SystemExit):
        cli.main([name, "--help"])
    out = capsys.readouterr().out
    assert "--operator" in out and "residual" in out
