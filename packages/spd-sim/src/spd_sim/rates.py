"""Rates shared by the whole stack, defined once. Frequencies in Hz, periods in seconds."""

from __future__ import annotations

SIM_HZ = 480
"""MuJoCo physics step rate (timestep 1/480 s)."""
CONTROL_HZ = 60
"""Teleop control, VR streaming and sim recording rate."""
SUBSTEPS_PER_CONTROL = SIM_HZ // CONTROL_HZ  # 8 physics steps per control tick
FOLLOWER_HZ = 120
"""Real arm and hand follower loops."""
SERVO_HZ = 250
"""DM motor driver servo thread."""
CAMERA_FPS = 30
TRAIN_HZ = 30
"""Training grid."""
TICKS_PER_POLICY_STEP = (
    CONTROL_HZ // TRAIN_HZ
)  # 2 control ticks per 30 Hz policy step (command held or interpolated)
IMAGE_EVERY_STEPS = 8
"""Images enter the policy every 8th training step."""
ACTION_CHUNK = 8
"""Actions predicted per chunk."""
WINDOW_STEPS = 256
"""Training window length in 30 Hz steps."""

SIM_DT_S = 1.0 / SIM_HZ
CONTROL_DT_S = 1.0 / CONTROL_HZ
TRAIN_DT_S = 1.0 / TRAIN_HZ

__all__ = [
    "ACTION_CHUNK",
    "CAMERA_FPS",
    "CONTROL_DT_S",
    "CONTROL_HZ",
    "FOLLOWER_HZ",
    "IMAGE_EVERY_STEPS",
    "SERVO_HZ",
    "SIM_DT_S",
    "SIM_HZ",
    "SUBSTEPS_PER_CONTROL",
    "TICKS_PER_POLICY_STEP",
    "TRAIN_DT_S",
    "TRAIN_HZ",
    "WINDOW_STEPS",
]
