"""Headless table-tennis simulation: MuJoCo scenes, ball physics, rules, environments, recordings."""

import os

__version__ = "0.1.0"

# Offscreen rendering on a machine without a display goes through EGL; this must be chosen before
# mujoco is first imported anywhere in the process.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"
