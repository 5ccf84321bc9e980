"""Fixtures for the add-on tests, which run under the bpy wheel (.venv-bpy42, .venv-bpy311 and
.venv-bpy313: Blender 4.2, 5.0 and 5.3).

The session builds the extension zip with tools/build_extension.py and installs it with Blender's
own `extensions.package_install_files` into a throwaway user folder, as a user would; MuJoCo then
comes from the wheels the extension bundles. Each test starts from an empty file.
Under an interpreter without bpy (the main .venv) this folder is not collected: scripts/test.sh runs
it under each bpy environment.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

if importlib.util.find_spec("bpy") is None:
    collect_ignore_glob = ["test_*.py"]
else:
    # Before bpy is imported: keep Blender's user folders (extensions, config) out of the home folder.
    USER_DIR = Path(tempfile.mkdtemp(prefix="tts-blender-user-"))
    os.environ["BLENDER_USER_RESOURCES"] = str(USER_DIR)
    import bpy

    from tests.addon.helpers import simulate_file

ROOT = Path(__file__).resolve().parents[2]
_PLATFORMS = {"linux": "linux-x64", "win32": "windows-x64", "darwin": "macos-arm64"}


def _platform() -> str:
    return _PLATFORMS[sys.platform]


@pytest.fixture(scope="session")
def extension_zip() -> Path:
    """The freshly built zip for this machine's platform (all three are built; wheels are cached)."""
    subprocess.run(
        [sys.executable, str(ROOT / "tools" / "build_extension.py")],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    zips = sorted((ROOT / "dist").glob(f"tabletennis_sim-*-{_platform().replace('-', '_')}.zip"))
    assert len(zips) == 1, zips
    return zips[0]


@pytest.fixture(scope="session")
def installed(extension_zip: Path) -> Path:
    """Install and enable the extension in the user repository; returns its folder."""
    result = bpy.ops.extensions.package_install_files(
        filepath=str(extension_zip), repo="user_default", enable_on_install=True
    )
    assert result == {"FINISHED"}
    folder = USER_DIR / "extensions" / "user_default" / "tabletennis_sim"
    assert folder.is_dir()
    assert hasattr(bpy.types.Scene, "tabletennis")
    return folder


@pytest.fixture
def scene(installed: Path):
    """An empty file's scene with the add-on enabled."""
    bpy.ops.wm.read_homefile(use_empty=True)
    return bpy.context.scene


@pytest.fixture(scope="session")
def humanoid_recording(installed: Path, tmp_path_factory) -> Path:
    """Player 0 a humanoid (PD-held ready pose), player 1 a floating paddle that serves at it."""
    bpy.ops.wm.read_homefile(use_empty=True)
    path = tmp_path_factory.mktemp("rec") / "humanoid.npz"
    return simulate_file(
        bpy.context.scene, path, p0_kind="humanoid", p0_height_m=1.8, first_server=1, points=2, seed=1
    )


@pytest.fixture(scope="session")
def playing_humanoid_recording(installed: Path, tmp_path_factory) -> Path:
    """Player 0 a humanoid with the shipped controller, served at by a floating paddle: the first seed
    at which it touches a ball (it touches about one in six)."""
    from tests.addon.helpers import load

    bpy.ops.wm.read_homefile(use_empty=True)
    folder = tmp_path_factory.mktemp("rec")
    for seed in range(20):
        path = simulate_file(
            bpy.context.scene, folder / f"playing_{seed}.npz", p0_kind="humanoid", p0_height_m=1.75,
            first_server=1, points=3, seed=seed,
        )  # fmt: skip
        if any(e["kind"] == "hit" and e["player"] == 0 and e.get("skill") for e in load(path).events):
            return path
    raise AssertionError("in 20 seeds the shipped humanoid controller touched no ball")


@pytest.fixture(scope="session")
def rally_recording(installed: Path, tmp_path_factory) -> Path:
    """Two floating players: rallies full of hits and bounces."""
    bpy.ops.wm.read_homefile(use_empty=True)
    path = tmp_path_factory.mktemp("rec") / "rally.npz"
    return simulate_file(bpy.context.scene, path, points=2, seed=2)


_EXIT_STATUS: list[int] = []


def pytest_sessionfinish(session, exitstatus) -> None:
    _EXIT_STATUS.append(int(exitstatus))


def pytest_unconfigure(config) -> None:
    """Blender 4.2's bpy module crashes (SIGSEGV) at interpreter exit once its bundled Rigify has been
    enabled (measured: a bare script that only enables it exits with 139; 5.0 and 5.3 exit cleanly). The
    Rigify tests run there too, so under 4.2 the session ends here, after pytest has reported and written
    its XML, with pytest's own exit status."""
    if importlib.util.find_spec("bpy") is None or bpy.app.version >= (4, 3, 0):
        return
    import addon_utils

    if "rigify" in {m.__name__ for m in addon_utils.modules() if addon_utils.check(m.__name__)[1]}:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS[-1] if _EXIT_STATUS else 1)
