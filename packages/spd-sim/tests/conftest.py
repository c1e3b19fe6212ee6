import os

# MuJoCo reads MUJOCO_GL at its first import: set the headless default before any test module imports it
# (test_camera.py renders with mujoco.Renderer).
os.environ.setdefault("MUJOCO_GL", "egl")
