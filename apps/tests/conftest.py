"""Fixtures of the apps tests: one scripted Jenga episode, recorded once per session (~15 s on 2 cores)."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("LP_NUM_THREADS", "1")  # see spd_apps.cli._environment_defaults


@pytest.fixture(scope="session")
def jenga_episode(tmp_path_factory):
    """(EpisodeResult, path) of the scripted operator's Jenga push, seed 0, recorded through SimEpisodeWriter."""
    from spd_vr.scripted import run_episode

    out = tmp_path_factory.mktemp("scripted")
    result = run_episode("jenga_tower_extract", 0, out)
    return result, result.path
