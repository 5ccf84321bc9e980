"""The built extension: what the zips hold, and that the installed copy is what runs."""

from __future__ import annotations

import sys
import tomllib
import zipfile
from pathlib import Path

import bpy

ROOT = Path(__file__).resolve().parents[2]


def test_zip_bundles_mujoco_for_both_pythons_but_not_numpy(extension_zip: Path) -> None:
    with zipfile.ZipFile(extension_zip) as z:
        names = z.namelist()
        manifest = tomllib.loads(z.read("blender_manifest.toml").decode())
    wheels = [n for n in names if n.startswith("wheels/")]
    for py in ("cp311", "cp313"):
        assert any(n.startswith("wheels/mujoco_core-") and f"-{py}-" in n for n in wheels), wheels
    assert not any(Path(n).name.startswith("numpy-") for n in wheels)
    # A split-platform build records this zip's own wheels and platform in [build.generated].
    generated = manifest["build"]["generated"]
    assert sorted(f"./{w}" for w in wheels) == sorted(generated["wheels"])
    assert generated["platforms"] == [extension_zip.stem.rsplit("-", 1)[1].replace("_", "-")]
    # The extension source is the repo root minus what [build] excludes.
    assert "__init__.py" in names and "addon/bake.py" in names and "sim_backend/match/loop.py" in names
    assert not any(n.startswith(("training/", "tests/", "docs/", "tools/")) for n in names)
    # Humanoids play with the shipped tracker and the stroke library; experiments stay out.
    assert "presets/controllers/tracker.npz" in names and "presets/motions/manifest.json" in names
    assert sum(n.startswith("presets/motions/") and n.endswith(".npz") for n in names) == 127
    assert not any(n.startswith("presets/controllers/experimental/") for n in names)


def test_each_platform_zip_holds_only_its_wheels(extension_zip: Path) -> None:
    tags = {"linux_x64": "manylinux", "windows_x64": "win_amd64", "macos_arm64": "macosx"}
    for platform, tag in tags.items():
        (path,) = (ROOT / "dist").glob(f"tabletennis_sim-*-{platform}.zip")
        with zipfile.ZipFile(path) as z:
            binary = [n for n in z.namelist() if n.startswith("wheels/") and not n.endswith("-none-any.whl")]
        assert binary and all(tag in n for n in binary), (platform, binary)


def test_installed_copy_runs_its_own_sim_backend_and_bundled_mujoco(installed: Path, scene) -> None:
    import mujoco

    assert bpy.ops.tabletennis.create_arena() == {"FINISHED"}
    sim = sys.modules["sim_backend"]
    assert Path(sim.__file__).resolve().is_relative_to(installed.resolve())
    # MuJoCo is installed from the bundled wheel into Blender's extension site-packages.
    assert ".local" in Path(mujoco.__file__).parts and "extensions" in Path(mujoco.__file__).parts


def _rna(cls):
    if issubclass(cls, bpy.types.Operator):  # an operator's properties live on its RNA type
        group, name = cls.bl_idname.split(".")
        return getattr(getattr(bpy.ops, group), name).get_rna_type()
    return cls.bl_rna


def test_every_property_has_a_tooltip(installed: Path) -> None:
    addon = sys.modules[next(n for n in sys.modules if n.endswith("tabletennis_sim.addon"))]
    declared = [
        (cls, name)
        for cls in addon.CLASSES
        for name in getattr(cls, "__annotations__", {})
        if not name.startswith("_")
    ]
    assert len(declared) > 25
    for cls, name in declared:
        assert _rna(cls).properties[name].description, f"{cls.__name__}.{name} has no tooltip"
