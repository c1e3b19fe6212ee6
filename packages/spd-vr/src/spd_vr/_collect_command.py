"""`spd collect`: run a collection session (sim server + WebXR client + pedal + recording).

    spd collect --scene jenga --operator ana [--task jenga_tower] [--viser]

`--operator NAME` loads that operator's finger calibration (`spd calibrate --operator NAME` writes it to
`~/.spd/operators/NAME.json`; `--operators-dir` or $SPD_OPERATORS_DIR override the folder); a missing one
is an error naming the known operators; `--operator nominal` uses the nominal map. Episodes record the
calibration's file hash and version.

`main(argv)` is the whole command (apps' `spd collect` calls it); `add_arguments` / `run` let a parent
parser embed it. Prints the page URL (with the session token) to open in the headset; see README.md for the
USB tether (`adb reverse`) and LAN (TLS) set-ups. Pedal keys also work in this terminal (`PedalKeys`).
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path

from spd_retarget import CalibrationFileError, load_operator_calibration
from spd_vr._collection_session import Collection, CollectionConfig
from spd_vr._pedal import PedalKeys
from spd_vr._server import ServerConfig, SimServer
from spd_vr._sim_loop import SimLoop, SimLoopConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scene", required=True, help="scene to collect in (spd-sim scene registry)")
    parser.add_argument(
        "--task", default=None, help="one task of the scene; default: a random task per reset"
    )
    parser.add_argument(
        "--operator",
        required=True,
        help="operator whose finger calibration to load (`spd calibrate`); 'nominal': the nominal map",
    )
    parser.add_argument(
        "--operators-dir",
        type=Path,
        default=None,
        help="folder of operator calibrations (default $SPD_OPERATORS_DIR or ~/.spd/operators)",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("episodes"), help="episode folder (default ./episodes)"
    )
    parser.add_argument("--no-record", action="store_true", help="record nothing (practice / debugging)")
    parser.add_argument("--seed", type=int, default=None, help="seed of the task draws (default: random)")
    parser.add_argument("--host", default="127.0.0.1", help="interface (default 127.0.0.1; 0.0.0.0 = LAN)")
    parser.add_argument("--port", type=int, default=8765, help="HTTP + WebSocket port (default 8765)")
    parser.add_argument("--token", default=None, help="session token (default: a fresh random one)")
    parser.add_argument("--tls-cert", type=Path, default=None, help="TLS certificate (PEM) for LAN use")
    parser.add_argument("--tls-key", type=Path, default=None, help="TLS private key (PEM)")
    parser.add_argument("--viser", action="store_true", help="also serve a Viser debug view of the sim")
    parser.add_argument("--viser-port", type=int, default=8080, help="Viser port (default 8080)")
    parser.add_argument(
        "--hands-file", type=Path, default=None, help="recorded hand stream (.npz) for --viser"
    )
    parser.add_argument(
        "--rt-priority",
        type=int,
        default=10,
        help="SCHED_FIFO priority of the sim thread (Linux, 1-99; 0: off; default 10, off where not permitted)",
    )
    parser.add_argument("--duration-s", type=float, default=None, help="stop after this long (tests, demos)")


def run(args: argparse.Namespace) -> int:
    if (args.tls_cert is None) != (args.tls_key is None):
        raise ValueError("--tls-cert and --tls-key go together")
    try:
        calibration = load_operator_calibration(args.operator, args.operators_dir)
    except CalibrationFileError as e:
        print(f"spd collect: error: {e}", file=sys.stderr, flush=True)
        return 2
    collection = Collection(
        CollectionConfig(
            scene=args.scene,
            task=args.task,
            operator=args.operator,
            calibration=calibration,
            out_dir=None if args.no_record else args.out,
            seed=args.seed,
        )
    )
    sim = SimLoop(collection, config=SimLoopConfig(realtime_priority=args.rt_priority or None))
    server = SimServer(
        sim,
        ServerConfig(
            host=args.host, port=args.port, token=args.token, tls_cert=args.tls_cert, tls_key=args.tls_key
        ),
    )
    view = None
    if args.viser:
        from spd_vr._debug_view import ViserDebugView
        from spd_vr._hand_stream import RecordedHandStream

        hands = RecordedHandStream.load(args.hands_file) if args.hands_file else None
        # Viser checks no session token and its gizmos drive the robot: the view never leaves localhost
        # (from another machine: ssh -L 8080:localhost:8080 this-host).
        view = ViserDebugView(sim, host="127.0.0.1", port=args.viser_port, hands=hands)
    server.start()
    if view is not None:
        view.start()
    print(
        f"spd collect: operator {calibration.operator}, calibration "
        f"{calibration.path or 'nominal map'} (sha256 {calibration.sha256[:12]})",
        flush=True,
    )
    print(f"spd collect: {collection.scene.prompt}", flush=True)
    print(f"spd collect: open {server.url}", flush=True)
    if view is not None:
        print(f"spd collect: Viser debug view on {view.url}", flush=True)
    if view is not None and server.lan:
        print("spd collect: the Viser debug view stays on 127.0.0.1 (it has no token check)", flush=True)
    if server.lan and args.tls_cert is None:
        print("spd collect: warning: LAN mode without TLS; WebXR needs HTTPS there (see README)", flush=True)
    stop = threading.Event()
    keys = _start_terminal_keys(sim, stop)
    t0 = time.monotonic()
    try:
        while not stop.is_set() and (args.duration_s is None or time.monotonic() - t0 < args.duration_s):
            stop.wait(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        stop.set()
        if view is not None:
            view.stop()
        server.stop()
        if keys is not None:
            keys()
    c = collection
    print(f"spd collect: {c.saved} episodes saved, {c.skipped} skipped; last file {c.last_path}", flush=True)
    return 0


def _start_terminal_keys(sim: SimLoop, stop: threading.Event):
    """Pedal keys typed in this terminal (raw mode) when stdin is a TTY; returns a restore function."""
    if not sys.stdin.isatty():
        return None
    import termios
    import tty

    fd = sys.stdin.fileno()
    old = termios.tcgetattr(fd)
    tty.setcbreak(fd)
    keys = PedalKeys()

    def read() -> None:
        import select

        while not stop.is_set():
            ready, _, _ = select.select([fd], [], [], 0.2)
            if not ready:
                continue
            key = os.read(fd, 1).decode(errors="ignore")
            if key == "q":
                stop.set()
                return
            action = keys.action_for(key)
            if action is not None:
                outcome = sim.submit_action(action).result(timeout=10)
                print(f"[{action}] {outcome.text}", flush=True)

    threading.Thread(target=read, name="spd-vr-keys", daemon=True).start()
    return lambda: termios.tcsetattr(fd, termios.TCSADRAIN, old)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="spd collect", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
