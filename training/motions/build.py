"""Build the whole library deterministically into presets/motions/ with a manifest; a failed build writes nothing."""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path

from sim_backend.io.atomic import atomic_write
from sim_backend.skill.catalog import SKILLS
from sim_backend.skill.motion_clip import FORMAT_VERSION, MotionClip, save_clip
from training.motions.classifier import held_out_accuracy
from training.motions.footwork import footwork_specs, plan_footwork
from training.motions.kinematics import PlayerModel, player_model
from training.motions.plan import FPS, MotionPlan, solve_plan
from training.motions.quality import ClipQuality, clip_quality, quality_failures
from training.motions.strokes import plan_stroke, variations

DEFAULT_OUT = Path(__file__).resolve().parents[2] / "presets" / "motions"
MANIFEST = "manifest.json"
GENERATOR_VERSION = 1
# Every HELD_OUT_EVERY-th variation of a skill is kept out of the classifier's training set.
HELD_OUT_EVERY = 4
MIN_CLASSIFIER_ACCURACY = 0.95


class BuildError(RuntimeError):
    """The library failed its checks; the message lists every failing clip."""


@dataclass(frozen=True)
class LibraryEntry:
    """One clip to build: its file stem, the generator module and how to plan it."""

    name: str
    generator: str
    index: int  # variation index (0 for footwork)
    plan: Callable[[PlayerModel], MotionPlan]


def library_entries() -> list[LibraryEntry]:
    """Every clip of the library: 24 variations per skill, then the footwork clips."""
    entries = [
        LibraryEntry(v.name, "training.motions.strokes", v.index, lambda pm, v=v: plan_stroke(pm, v))
        for skill in SKILLS
        for v in variations(skill)
    ]
    entries += [
        LibraryEntry(s.name, "training.motions.footwork", 0, lambda pm, s=s: plan_footwork(pm, s))
        for s in footwork_specs()
    ]
    return entries


def build_clip(entry: LibraryEntry, pm: PlayerModel | None = None) -> MotionClip:
    """Plan and solve one entry."""
    pm = pm or player_model()
    plan = entry.plan(pm)
    generator = {"name": entry.generator, "version": GENERATOR_VERSION, "params": plan.params}
    return solve_plan(pm, plan, generator, entry.name)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _summary(
    clips: dict[str, MotionClip], qualities: dict[str, ClipQuality], entries: Sequence[LibraryEntry]
) -> dict:
    per_skill: dict[str, dict] = {}
    for clip in clips.values():
        s = per_skill.setdefault(clip.skill, {"clips": 0, "speeds": []})
        s["clips"] += 1
        if clip.contact_frame >= 0:
            s["speeds"].append(clip.contact_speed_mps)
    for s in per_skill.values():
        speeds = s.pop("speeds")
        if speeds:
            s["contact_speed_mps"] = [min(speeds), max(speeds)]
    index = {e.name: e.index for e in entries}
    strokes = [c for c in clips.values() if c.contact_frame >= 0]
    test = [
        c
        for n, c in clips.items()
        if c.contact_frame >= 0 and index[n] % HELD_OUT_EVERY == HELD_OUT_EVERY - 1
    ]
    train = [c for c in strokes if all(c is not t for t in test)]
    q = list(qualities.values())
    return {
        "skills": per_skill,
        "max_foot_slide_m": max(x.foot_slide_m for x in q),
        "min_joint_limit_margin_rad": min(x.joint_limit_margin_rad for x in q),
        "max_joint_speed_radps": max(x.max_joint_speed_radps for x in q),
        "max_joint_accel_radps2": max(x.max_joint_accel_radps2 for x in q),
        "max_penetration_m": max(x.max_penetration_m for x in q),
        "classifier_held_out_accuracy": held_out_accuracy(train, test) if test and train else math.nan,
        "classifier_held_out_clips": len(test),
    }


def build_library(
    out_dir: str | Path = DEFAULT_OUT,
    entries: Sequence[LibraryEntry] | None = None,
    log: Callable[[str], None] = lambda s: None,
) -> dict:
    """Build, check and write the library; returns the manifest. BuildError leaves `out_dir` as it was."""
    out_dir = Path(out_dir)
    entries = list(library_entries() if entries is None else entries)
    pm = player_model()
    start = time.perf_counter()
    clips: dict[str, MotionClip] = {}
    qualities: dict[str, ClipQuality] = {}
    failures: list[str] = []
    for e in entries:
        try:
            clip = build_clip(e, pm)
        except ValueError as err:  # a clip the format refuses (ClipError) or a bad plan
            failures.append(f"{e.name}: {err}")
            continue
        clips[e.name], qualities[e.name] = clip, clip_quality(clip)
        failures += [f"{e.name}: {why}" for why in quality_failures(clip, qualities[e.name])]
    summary = _summary(clips, qualities, entries) if clips else {}
    acc = summary.get("classifier_held_out_accuracy", math.nan)
    if summary.get("classifier_held_out_clips") and not acc >= MIN_CLASSIFIER_ACCURACY:
        failures.append(
            f"skills not separable: held-out classifier accuracy {acc:.3f} < {MIN_CLASSIFIER_ACCURACY}"
        )
    if failures:
        raise BuildError(f"{len(failures)} problem(s); {out_dir} left untouched:\n  " + "\n  ".join(failures))

    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = out_dir.parent / f".{out_dir.name}.staging-{os.getpid()}"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir()
    try:
        listing = []
        for e in entries:
            path = save_clip(clips[e.name], staging / f"{e.name}.npz")
            c = clips[e.name]
            listing.append(
                {
                    "file": path.name,
                    "name": e.name,
                    "skill": c.skill,
                    "generator": e.generator,
                    "frames": c.n_frames,
                    "duration_s": round(c.duration_s, 6),
                    "contact_frame": c.contact_frame,
                    "sha256": _sha256(path),
                    "quality": qualities[e.name].as_dict(),
                }
            )
        manifest = {
            "format_version": FORMAT_VERSION,
            "made_by": "python -m training.motions build",
            "generator_version": GENERATOR_VERSION,
            "fps": FPS,
            "player": {"handedness": pm.config.handedness, "height_m": pm.config.height_m},
            "versions": {p: version(p) for p in ("mujoco", "mink", "numpy", "daqp")},
            "summary": summary,
            "clips": listing,
        }
        with atomic_write(staging / MANIFEST, suffix=".json") as tmp:
            tmp.write_text(json.dumps(manifest, indent=1, sort_keys=True, allow_nan=True) + "\n")
        _swap_in(staging, out_dir)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    log(f"built {len(entries)} clips into {out_dir} in {time.perf_counter() - start:.1f} s")
    return manifest


def _swap_in(staging: Path, out_dir: Path) -> None:
    """Replace out_dir by staging with two renames; the old library is removed only once the new one is in place."""
    old = out_dir.parent / f".{out_dir.name}.old-{os.getpid()}"
    if out_dir.exists():
        os.replace(out_dir, old)
    try:
        os.replace(staging, out_dir)
    except BaseException:
        if old.exists():
            os.replace(old, out_dir)
        raise
    shutil.rmtree(old, ignore_errors=True)
