"""Settings of the apps tests: headless MuJoCo rendering, one llvmpipe thread."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("LP_NUM_THREADS", "1")  # see spd_apps.cli._environment_defaults
