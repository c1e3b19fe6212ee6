"""`spd collect ...`: VR demonstration collection in sim, spd-vr's entry point (`spd_vr.collect_command(argv)`).

    spd collect --scene jenga --operator ana    (open the printed URL in the headset; `spd collect --help`)

Episodes are written through spd-data's SimEpisodeWriter. Without a headset, `spd script` records the
same kind of episodes with the scripted operator.
"""

from __future__ import annotations

import argparse

from spd_apps.passthrough import run_passthrough

CANDIDATES = [("spd_vr", "collect_command")]


PASSTHROUGH = True


def run(args: argparse.Namespace) -> int:
    return run_passthrough("spd-vr", CANDIDATES, "the VR collection server", args.argv)
