"""Process-wide setup for the whole test suite."""

import importlib.util

# torch's optimisers import triton, whose bundled LLVM crashes the process (static initialisers
# clashing with libLLVM) when Mesa's LLVM, loaded by headless EGL rendering, is already in it.
# Loading triton first is safe both ways, so do it before anything renders.
if importlib.util.find_spec("triton") is not None:
    import triton  # noqa: F401

# Headless rendering goes through EGL; sim_backend chooses it, and must do so before any test module
# imports mujoco itself.
import sim_backend  # noqa: E402, F401
