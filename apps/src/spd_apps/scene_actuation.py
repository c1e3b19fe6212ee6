"""`--actuation {servo,follower}` of the commands that run sim trials (`spd script`, `spd eval`).

    servo      (default) the model's ideal position servos (`SceneConfig.actuation` None; the pre-training data's)
    follower   the real arms' control path: `spd_hw.FollowerActuation` (the arm follower's PD + gravity
               compensation at 120 Hz on the DM driver's quantized 250 Hz reading, the DM motor law clamped
               to T_MAX at 480 Hz; hands stay position servos, as the real hand is)
The target domain stands in for the real robot: run it as `--domain target --actuation follower` (what
`spd experiment` composes for its target domain).

spd-vr cannot import spd-hw, so the composition lives here: `with_actuation(scene_config, name)`.
"""

from __future__ import annotations

import argparse
import dataclasses

ACTUATIONS = ("servo", "follower")


def add_actuation_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--actuation",
        choices=ACTUATIONS,
        default="servo",
        help="how the sim arms are actuated: servo (default: the model's ideal position servos) or follower "
        "(spd-hw's follower PD + gravity comp at 120 Hz on emulated DM motors: the real arms' control path)",
    )


def with_actuation(scene_config, actuation: str):
    """`scene_config` (an `spd_sim.SceneConfig`) with the arms actuated as `actuation` (one of `ACTUATIONS`)."""
    if actuation not in ACTUATIONS:
        raise ValueError(f"unknown actuation {actuation!r}; valid: {', '.join(ACTUATIONS)}")
    if actuation == "servo":
        return dataclasses.replace(scene_config, actuation=None)
    from spd_hw import FollowerActuation

    # The class itself is the factory of the default configuration (`scene -> FollowerActuation`): configs
    # built twice compare equal and pickle by name.
    return dataclasses.replace(scene_config, actuation=FollowerActuation)
