"""`spd collect ...`: VR demonstration collection in sim, spd-vr's entry point (`spd_vr.main(argv)`).

    spd collect --task jenga_tower_extract --out episodes/    (flags: `spd collect --help`)

Episodes are written through spd-data's SimEpisodeWriter. Without a headset, `spd script` records the
same kind of episodes with the scripted operator.
"""

from __future__ import annotations

import argparse

from spd_apps.passthrough import run_passthrough

CANDIDATES = [("spd_vr", "main"), ("spd_vr.collect", "main"), ("spd_vr.server", "main")]


PASSTHROUGH = True


def run(args: argparse.Namespace) -> int:
    return run_passthrough("spd-vr", CANDIDATES, "the VR collection server", args.argv)
