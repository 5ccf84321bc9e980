"""Build the Blender extension zips into dist/: the add-on, sim_backend and MuJoCo's and daqp's wheels.

    .venv/bin/python tools/build_extension.py              # dist/tabletennis_sim-<ver>-<platform>.zip
    .venv/bin/python tools/build_extension.py --platforms linux-x64

Only what the add-on imports at run time is bundled: `mujoco-core` (the `mujoco` package itself; the
`mujoco` distribution on top of it only adds the studio viewer, its web build, PyOpenGL, glfw and
websockets) and daqp (the whole-body controller's QP solver), with their dependencies except numpy,
which Blender ships. They are downloaded once per platform and Python version (cp311 for Blender
4.2-5.0, cp313 for 5.1+) into dist/wheel-cache/, then a staged copy of the extension source gets a
manifest listing them, and Blender's own tooling (`blender_ext.py`, found inside a bpy wheel)
validates it and builds one zip per platform. Every entry of a zip then gets the same timestamp, so a
rebuild of the same tree gives the same bytes.
"""

from __future__ import annotations

import argparse
import glob
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DIST = ROOT / "dist"
CACHE = DIST / "wheel-cache"
MUJOCO_VERSION = "4.0.1"
DAQP_VERSION = "0.11.0"  # the whole-body controller's QP solver (sim_backend.wbc.qp)
PYTHON_VERSIONS = ("3.11", "3.13")
# Blender platform -> pip platform tags that its wheels may carry.
PLATFORM_TAGS: dict[str, tuple[str, ...]] = {
    "linux-x64": ("manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"),
    "windows-x64": ("win_amd64",),
    "macos-arm64": tuple(f"macosx_{v}_0_arm64" for v in range(11, 16))
    + tuple(f"macosx_{v}_0_universal2" for v in range(11, 16)),
}
# What the extension is made of (the repo root is its source; everything else is excluded).
SOURCE_ITEMS = ("__init__.py", "addon", "sim_backend", "presets", "LICENSE")
NOT_BUNDLED = ("numpy",)  # Blender's own numpy is used
# Every zip entry's timestamp (the files' own, and the "now" of the manifest the build writes).
ENTRY_TIME = (2026, 1, 1, 0, 0, 0)


def download_wheels(platform: str, python: str) -> list[Path]:
    """mujoco-core's and daqp's wheels (and their dependencies') for one platform and Python, cached under dist/."""
    cache = CACHE / f"{platform}-cp{python.replace('.', '')}-mujoco-core{MUJOCO_VERSION}-daqp{DAQP_VERSION}"
    done = cache / ".complete"
    if not done.exists():
        cache.mkdir(parents=True, exist_ok=True)
        abi = f"cp{python.replace('.', '')}"
        cmd = [sys.executable, "-m", "pip", "download", f"mujoco-core=={MUJOCO_VERSION}"]
        cmd += [f"daqp=={DAQP_VERSION}"]
        cmd += ["--only-binary=:all:"]
        cmd += [f"--platform={tag}" for tag in PLATFORM_TAGS[platform]]
        cmd += [f"--python-version={python}", "--implementation=cp", f"--abi={abi}", "--abi=abi3"]
        cmd += ["--abi=none", "--quiet", "--dest", str(cache)]
        print(f"downloading mujoco-core {MUJOCO_VERSION} and daqp {DAQP_VERSION} wheels for {platform} / Python {python}",
              flush=True)  # fmt: skip
        subprocess.run(cmd, check=True)
        done.touch()
    wheels = sorted(cache.glob("*.whl"))
    return [w for w in wheels if not w.name.lower().startswith(tuple(f"{n}-" for n in NOT_BUNDLED))]


def find_blender_ext() -> Path:
    """Blender's extension command line, from a bpy wheel installed in one of the repo's bpy venvs."""
    pattern = str(
        ROOT / ".venv-bpy*/lib/python3*/site-packages/bpy/*/scripts/addons_core/bl_pkg/cli/blender_ext.py"
    )
    found = sorted(glob.glob(pattern))
    if not found:
        raise SystemExit(
            "blender_ext.py not found: create a bpy environment first (bash scripts/setup.sh --bpy) "
            "or pass --blender-ext"
        )
    return Path(found[-1])


def _toml_list(values: list[str]) -> str:
    return "[\n" + "".join(f'  "{v}",\n' for v in values) + "]"


def stage(platforms: list[str], wheels: list[Path], stage_dir: Path) -> dict:
    """Copy the extension source and wheels to `stage_dir` with a manifest listing both."""
    if stage_dir.exists():
        shutil.rmtree(stage_dir)
    stage_dir.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "PROGRESS.md")
    for item in SOURCE_ITEMS:
        src = ROOT / item
        if src.is_dir():
            shutil.copytree(src, stage_dir / item, ignore=ignore)
        elif src.exists():
            shutil.copy2(src, stage_dir / item)
    (stage_dir / "wheels").mkdir()
    names = []
    for wheel in wheels:
        if not (stage_dir / "wheels" / wheel.name).exists():
            shutil.copy2(wheel, stage_dir / "wheels" / wheel.name)
            names.append(f"./wheels/{wheel.name}")
    text = (ROOT / "blender_manifest.toml").read_text()
    manifest = tomllib.loads(text)
    if "wheels" in manifest or "platforms" in manifest:
        raise SystemExit("blender_manifest.toml must not list wheels or platforms: the build adds them")
    # Top-level keys must come before the first table ([permissions]).
    head, sep, tail = text.partition("\n[")
    generated = f"platforms = {_toml_list(platforms)}\nwheels = {_toml_list(sorted(names))}\n"
    (stage_dir / "blender_manifest.toml").write_text(f"{head.rstrip()}\n\n{generated}{sep}{tail}")
    return manifest


def fix_entry_times(path: Path) -> None:
    """Rewrite the zip at `path` with every entry dated ENTRY_TIME (same names, order, contents, compression)."""
    rewritten = path.with_suffix(".tmp")
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(rewritten, "w") as dst:
        for info in src.infolist():
            entry = zipfile.ZipInfo(info.filename, date_time=ENTRY_TIME)
            entry.compress_type, entry.external_attr = info.compress_type, info.external_attr
            dst.writestr(entry, src.read(info), compresslevel=9)  # blender_ext.py's level
    rewritten.replace(path)


def build(platforms: list[str], blender_ext: Path, out_dir: Path) -> list[Path]:
    wheels = [w for p in platforms for py in PYTHON_VERSIONS for w in download_wheels(p, py)]
    stage_dir = DIST / "stage" / "tabletennis_sim"
    manifest = stage(platforms, wheels, stage_dir)
    cli = [sys.executable, str(blender_ext)]
    subprocess.run([*cli, "validate", str(stage_dir)], check=True)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = f"{manifest['id']}-{manifest['version']}"
    for old in out_dir.glob(f"{stem}-*.zip"):
        old.unlink()
    subprocess.run(
        [*cli, "build", "--source-dir", str(stage_dir), "--output-dir", str(out_dir), "--split-platforms"],
        check=True,
    )
    zips = sorted(out_dir.glob(f"{stem}-*.zip"))
    for z in zips:
        fix_entry_times(z)
        subprocess.run([*cli, "validate", str(z)], check=True)
    return zips


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--platforms",
        default=",".join(PLATFORM_TAGS),
        help=f"comma-separated Blender platforms (default: all of {', '.join(PLATFORM_TAGS)})",
    )
    parser.add_argument("--blender-ext", type=Path, help="path to Blender's blender_ext.py")
    parser.add_argument("--out", type=Path, default=DIST, help="output folder (default: dist/)")
    args = parser.parse_args(argv)
    platforms = [p.strip() for p in args.platforms.split(",") if p.strip()]
    unknown = [p for p in platforms if p not in PLATFORM_TAGS]
    if unknown:
        parser.error(f"--platforms: unknown {', '.join(unknown)}; known: {', '.join(PLATFORM_TAGS)}")
    for z in build(platforms, args.blender_ext or find_blender_ext(), args.out):
        print(
            f"built {z.relative_to(ROOT) if z.is_relative_to(ROOT) else z} ({z.stat().st_size / 1e6:.1f} MB)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
