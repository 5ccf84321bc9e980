"""Training: the reference-motion library, learning and export of controller bundles."""

import importlib.util

# torch's optimisers import triton, whose bundled LLVM crashes the process (static initialisers
# clashing with libLLVM) when Mesa's LLVM, loaded by headless EGL rendering, is already in it.
# Loading triton first is safe both ways, so do it before anything renders.
if importlib.util.find_spec("triton") is not None:
    import triton  # noqa: F401

# sim_backend picks the headless OpenGL backend (EGL), which must happen before mujoco is first imported.
import sim_backend  # noqa: F401, E402
