"""Install the freshly built extension into a throwaway Blender user folder (for scripts under bpy).

Call before anything imports bpy: Blender reads BLENDER_USER_RESOURCES when it starts.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_PLATFORMS = {"linux": "linux-x64", "win32": "windows-x64", "darwin": "macos-arm64"}


def install_extension():
    """Build this platform's zip, install and enable it as a user would; returns the bpy module."""
    platform = _PLATFORMS[sys.platform]
    subprocess.run(
        [sys.executable, str(ROOT / "tools" / "build_extension.py"), "--platforms", platform],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    (zip_path,) = (ROOT / "dist").glob(f"tabletennis_sim-*-{platform.replace('-', '_')}.zip")
    # Never touch the user's own Blender setup.
    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="tts-blender-")
    import bpy

    result = bpy.ops.extensions.package_install_files(
        filepath=str(zip_path), repo="user_default", enable_on_install=True
    )
    if result != {"FINISHED"} or not hasattr(bpy.types.Scene, "tabletennis"):
        raise SystemExit(f"installing {zip_path.name} failed")
    bpy.ops.wm.read_homefile(use_empty=True)
    # Make the extension's own sim_backend importable by name, as its operators do.
    backend = next(m for n, m in sys.modules.items() if n.endswith("tabletennis_sim.addon.backend"))
    backend.ensure_sim_backend()
    return bpy
