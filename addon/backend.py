"""Reach sim_backend from inside Blender: the copy shipped in the extension, importable as `sim_backend`.

sim_backend uses absolute imports (`from sim_backend.x import ...`), so the extension's copy is
registered under that top-level name (without touching sys.path). Reading recordings needs numpy
only; MuJoCo is imported only where a simulation runs (see worker.py).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

EXTENSION_ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIR = EXTENSION_ROOT / "sim_backend"
_ours: bool = False


def ensure_sim_backend() -> ModuleType:
    """Import sim_backend (the shipped copy unless one is already imported) and return it."""
    global _ours
    if "sim_backend" in sys.modules:
        return sys.modules["sim_backend"]
    spec = importlib.util.spec_from_file_location(
        "sim_backend", PACKAGE_DIR / "__init__.py", submodule_search_locations=[str(PACKAGE_DIR)]
    )
    if spec is None or spec.loader is None:
        raise ImportError(f"sim_backend not found in {PACKAGE_DIR}")
    module = importlib.util.module_from_spec(spec)
    sys.modules["sim_backend"] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules["sim_backend"]
        raise
    _ours = True
    return module


def release_sim_backend() -> None:
    """Forget the modules ensure_sim_backend imported (on unregister), so a reinstall loads fresh code."""
    global _ours
    if _ours:
        for name in [n for n in sys.modules if n == "sim_backend" or n.startswith("sim_backend.")]:
            del sys.modules[name]
        _ours = False


def load_recording(path: str | Path):
    """`sim_backend.io.recording.load_recording` (numpy only; no MuJoCo)."""
    ensure_sim_backend()
    from sim_backend.io.recording import load_recording as load

    return load(path)
