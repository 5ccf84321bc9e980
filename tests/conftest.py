"""Process-wide setup for the whole test suite."""

import importlib.util
import os

# torch's optimisers import triton, whose bundled LLVM crashes the process (static initialisers
# clashing with libLLVM) when Mesa's LLVM, loaded by headless EGL rendering, is already in it.
# Loading triton first is safe both ways, so do it before anything renders.
if importlib.util.find_spec("triton") is not None:
    import triton  # noqa: F401

# Headless rendering goes through EGL, chosen before any test module imports mujoco itself (as
# sim_backend/__init__.py does; importing sim_backend here would shadow the copy that the add-on
# tests' installed extension must use).
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"
