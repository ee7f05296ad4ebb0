"""Physical and data constants shared by every stage (SI units, Z up)."""

GRAVITY = 9.81
"""m/s², magnitude of gravity along -Z (docs/design.md conventions: gravity (0, 0, -9.81))."""

LEARNING_FPS = 20.0
"""Frames per second of training and evaluation motions (HUMOS §4.1: AMASS subsampled to 20 fps,
following Guo et al.)."""
