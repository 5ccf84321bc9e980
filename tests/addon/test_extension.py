"""The built extension: what the zips hold, and that the installed copy is what runs."""

from __future__ import annotations

import importlib.util
import sys
import tomllib
import zipfile
from pathlib import Path

import bpy

from tests.addon.helpers import load

ROOT = Path(__file__).resolve().parents[2]
# What the `mujoco` distribution adds on top of mujoco-core, none of which the add-on imports: the studio
# viewer, its web build, PyOpenGL, glfw, websockets (and `mujoco` itself, a package of one __init__.py).
NOT_BUNDLED = ("mujoco", "mujoco_studio", "mujoco_studio_wasm", "pyopengl", "glfw", "websockets", "numpy")
NOT_IMPORTABLE = ("mujoco.studio", "OpenGL", "glfw", "websockets")


def _distribution(wheel: str) -> str:
    """A wheel file's distribution name, normalised (`mujoco_core-4.0.1-cp311-...whl` -> "mujoco_core")."""
    return Path(wheel).name.split("-")[0].lower()


def test_zip_bundles_only_mujoco_core_and_daqp_for_both_pythons(extension_zip: Path) -> None:
    with zipfile.ZipFile(extension_zip) as z:
        names = z.namelist()
        manifest = tomllib.loads(z.read("blender_manifest.toml").decode())
    wheels = [n for n in names if n.startswith("wheels/")]
    # One wheel per distribution and Python (daqp's and mujoco-core's are all built per Python version).
    assert sorted((_distribution(n), n.split("-")[2]) for n in wheels) == [
        ("daqp", "cp311"), ("daqp", "cp313"), ("mujoco_core", "cp311"), ("mujoco_core", "cp313"),
    ]  # fmt: skip
    assert not {_distribution(n) for n in wheels} & set(NOT_BUNDLED)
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
            wheels = [n for n in z.namelist() if n.startswith("wheels/")]
        assert len(wheels) == 4 and all(tag in n for n in wheels), (platform, wheels)
        assert {_distribution(n) for n in wheels} == {"mujoco_core", "daqp"}, (platform, wheels)


def test_installed_copy_runs_its_own_sim_backend_and_bundled_mujoco(installed: Path, scene) -> None:
    import daqp
    import mujoco

    assert bpy.ops.tabletennis.create_arena() == {"FINISHED"}
    sim = sys.modules["sim_backend"]
    assert Path(sim.__file__).resolve().is_relative_to(installed.resolve())
    # MuJoCo and daqp are installed from the bundled wheels into Blender's extension site-packages ...
    site = Path(mujoco.__file__).parents[1]
    assert ".local" in site.parts and "extensions" in site.parts
    assert Path(daqp.__file__).resolve().is_relative_to(site.resolve())
    assert mujoco.__version__ == "4.0.1" and mujoco.MjModel.from_xml_string("<mujoco/>").nbody == 1
    # ... and nothing else: only their distributions, and none of what `mujoco` would have pulled in.
    installed_dists = {p.name.split("-")[0].lower() for p in site.glob("*.dist-info")}
    assert installed_dists == {"mujoco_core", "daqp"}
    assert [m for m in NOT_IMPORTABLE if importlib.util.find_spec(m) is not None] == []


def test_a_humanoid_match_on_the_whole_body_controller_runs_from_the_lean_install(
    scene, tmp_path: Path
) -> None:
    """The child process the GUI simulates in (module path: Blender's and the extension's only) plays a
    point: a humanoid on the whole-body controller (daqp's QP) serves at a floating paddle."""
    prefs = bpy.context.preferences.addons[
        next(a.module for a in bpy.context.preferences.addons if a.module.endswith("tabletennis_sim"))
    ].preferences
    s = scene.tabletennis
    s.player_0.kind, s.player_0.controller = "humanoid", "WBC"
    s.recording_path = str(tmp_path / "wbc.npz")
    s.points, s.seed, s.bake_after_simulate = 1, 11, False
    prefs.background_in_process = False
    try:
        assert bpy.ops.tabletennis.simulate() == {"FINISHED"}, s.status
    finally:
        prefs.background_in_process = True
    rec = load(tmp_path / "wbc.npz")
    assert rec.meta["settings"]["players"][0]["controller"] == "wbc"
    hits = [e for e in rec.events if e["kind"] == "hit"]
    assert hits and hits[0]["player"] == 0  # the humanoid served: its paddle struck the tossed ball
    assert [e["kind"] for e in rec.events].count("point") == 1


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
