import os

# MuJoCo reads MUJOCO_GL at its first import: set the headless default before any test imports it.
os.environ.setdefault("MUJOCO_GL", "egl")
