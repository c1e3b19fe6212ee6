"""`spd calibrate --operator NAME`: fit an operator's per-digit affine finger calibration with a guided pose
routine and write it to the operator's file.

    spd calibrate --operator ana                      VR: open the printed URL in the headset; the prompts
                                                      appear there (head-locked) and in this terminal
    spd calibrate --operator ana --source glove       real station: the Manus gloves, prompts in this terminal

Seven poses (flat, fist, four pinches, spread): each is prompted, given `--settle-s` to get there, then held
for `--hold-s` while both hands are recorded. Both hands are fitted (spd-retarget's `CalibrationRoutine`)
and the RMS residual per digit is reported in mm. A fit whose worst digit exceeds `--max-residual-mm`
(default 10 mm; the nominal hand's thumb fits to 6.9 mm) is rejected and nothing is written (exit 1):
redo it, holding each pose as prompted. An accepted fit is written to `<operators dir>/NAME.json`
(`~/.spd/operators`, or $SPD_OPERATORS_DIR, or `--operators-dir`), format `spd-operator-calibration`
version 1, replacing an older one. `spd collect`, `spd teleop` and the leader load it with `--operator NAME`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

SOURCES = ("vr", "glove")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--operator", required=True, help="operator name (letters, digits, '-', '_', '.')")
    parser.add_argument(
        "--source", default="vr", choices=SOURCES, help="vr: the headset's hands; glove: Manus"
    )
    parser.add_argument(
        "--operators-dir",
        type=Path,
        default=None,
        help="where operator files go (default $SPD_OPERATORS_DIR or ~/.spd/operators)",
    )
    parser.add_argument("--settle-s", type=float, default=1.5, help="time to get into each pose [s] (1.5)")
    parser.add_argument("--hold-s", type=float, default=2.0, help="recorded time per pose [s] (2.0)")
    parser.add_argument("--min-frames", type=int, default=10, help="valid frames per pose and hand (10)")
    parser.add_argument(
        "--max-residual-mm", type=float, default=None, help="accepted worst-digit RMS residual [mm] (10)"
    )
    parser.add_argument(
        "--timeout-s", type=float, default=None, help="give up after this long (default: never)"
    )
    vr = parser.add_argument_group("vr source (the spd-vr sim server and page, as `spd collect`)")
    vr.add_argument("--scene", default="jenga", help="scene shown meanwhile (default jenga)")
    vr.add_argument("--host", default="127.0.0.1", help="interface (default 127.0.0.1; 0.0.0.0 = LAN)")
    vr.add_argument("--port", type=int, default=8765, help="HTTP + WebSocket port (default 8765)")
    vr.add_argument("--token", default=None, help="session token (default: a fresh random one)")
    vr.add_argument("--tls-cert", type=Path, default=None, help="TLS certificate (PEM) for LAN use")
    vr.add_argument("--tls-key", type=Path, default=None, help="TLS private key (PEM)")
    glove = parser.add_argument_group("glove source (spd-hw's glove sources)")
    glove.add_argument("--glove-source", default="manus", help="manus (the SDK) or replay (default manus)")
    glove.add_argument("--glove-file", default=None, help="operator.h5 for --glove-source replay")


def run(args: argparse.Namespace) -> int:
    from spd_retarget import (
        MAX_FIT_RESIDUAL_MM,
        NOMINAL_OPERATOR,
        CalibrationRoutineConfig,
        RetargeterConfig,
        operator_calibration_path,
        save_operator_calibration,
    )

    if args.operator == NOMINAL_OPERATOR:
        raise ValueError(
            f"{NOMINAL_OPERATOR!r} names the nominal map and cannot be calibrated; choose another name"
        )
    path = operator_calibration_path(args.operator, args.operators_dir)  # checks the name before any work
    config = CalibrationRoutineConfig(
        settle_s=args.settle_s,
        hold_s=args.hold_s,
        min_frames_per_pose=args.min_frames,
        max_residual_mm=MAX_FIT_RESIDUAL_MM if args.max_residual_mm is None else args.max_residual_mm,
    )

    def prompt(text: str) -> None:
        print(f"spd calibrate: {text}", flush=True)

    if args.source == "vr":
        from spd_vr import ServerConfig, calibrate_in_vr

        if (args.tls_cert is None) != (args.tls_key is None):
            raise ValueError("--tls-cert and --tls-key go together")
        server = ServerConfig(
            host=args.host, port=args.port, token=args.token, tls_cert=args.tls_cert, tls_key=args.tls_key
        )
        result = calibrate_in_vr(
            args.operator,
            server,
            config,
            scene=args.scene,
            timeout_s=args.timeout_s,
            on_prompt=prompt,
            on_ready=lambda s: prompt(f"open {s.url} in the headset"),
        )
        source = "webxr"
    else:
        from spd_hw import calibrate_with_gloves

        source_args = {"path": args.glove_file} if args.glove_source == "replay" else {}
        result = calibrate_with_gloves(
            args.operator, args.glove_source, source_args, config, timeout_s=args.timeout_s, on_prompt=prompt
        )
        source = RetargeterConfig().keypoint_convention  # what the leader reads glove frames as
    print(result.report(), flush=True)
    if not result.accepted:
        print(
            f"spd calibrate: fit rejected: worst digit {result.max_residual_mm:.1f} mm > "
            f"{config.max_residual_mm:.1f} mm; nothing written to {path}. Hold each pose as prompted and retry.",
            file=sys.stderr,
            flush=True,
        )
        return 1
    saved = save_operator_calibration(args.operator, result.hands, source, args.operators_dir)
    print(
        f"spd calibrate: wrote {saved.path} (version {saved.version}, sha256 {saved.sha256[:12]}, "
        f"worst digit {saved.max_residual_mm:.1f} mm)",
        flush=True,
    )
    return 0
