"""`--domain {source,target}` of the commands that run sim trials (`spd script`, `spd eval`).

`source` (the default) is the pre-training domain, `spd_sim.SceneConfig()`; `target` is the target domain that
stands in for the real world, `SceneConfig(domain=spd_sim.TargetDomain())`: objects past their source sizes,
other colours and a textured table, other lighting, perturbed camera poses (the spd-sim README lists every
difference).
"""

from __future__ import annotations

import argparse

DOMAINS = ("source", "target")


def add_domain_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--domain",
        choices=DOMAINS,
        default="source",
        help="scene domain: source (pre-training, default) or target (spd_sim.TargetDomain: the stand-in "
        "for the real world)",
    )


def scene_config_for(domain: str):
    """The `spd_sim.SceneConfig` trials of `domain` (one of `DOMAINS`) build their scenes with."""
    import spd_sim

    if domain not in DOMAINS:
        raise ValueError(f"unknown domain {domain!r}; valid: {', '.join(DOMAINS)}")
    if domain == "source":
        return spd_sim.SceneConfig()
    return spd_sim.SceneConfig(domain=spd_sim.TargetDomain())
