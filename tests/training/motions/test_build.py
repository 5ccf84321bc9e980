"""The build: a manifest that says what made each clip, determinism, and nothing written when it fails."""

from __future__ import annotations

import dataclasses
import json

import pytest

from sim_backend.skill.motion_clip import load_clip, save_clip
from training.motions.build import BuildError, LibraryEntry, build_clip, build_library, library_entries
from training.motions.strokes import plan_stroke, variations


@pytest.fixture(scope="module")
def two_entries():
    entries = {e.name: e for e in library_entries()}
    return [entries["forehand_push_00"], entries["split_step"]]


def test_small_build_writes_clips_and_manifest(tmp_path, two_entries):
    out = tmp_path / "motions"
    manifest = build_library(out, two_entries)
    on_disk = json.loads((out / "manifest.json").read_text())
    assert on_disk == json.loads(json.dumps(manifest))
    assert sorted(p.name for p in out.iterdir()) == [
        "forehand_push_00.npz",
        "manifest.json",
        "split_step.npz",
    ]
    push = load_clip(out / "forehand_push_00.npz")
    assert push.meta["generator"]["name"] == "training.motions.strokes"
    assert push.meta["generator"]["params"]["skill"] == "forehand_push"
    assert on_disk["versions"]["mink"] and on_disk["made_by"].endswith("build")


def test_clips_are_deterministic(tmp_path, two_entries):
    a = save_clip(build_clip(two_entries[0]), tmp_path / "a.npz")
    b = save_clip(build_clip(two_entries[0]), tmp_path / "b.npz")
    assert a.read_bytes() == b.read_bytes()


def test_failed_build_overwrites_nothing(tmp_path, two_entries):
    out = tmp_path / "motions"
    out.mkdir()
    (out / "keep.txt").write_text("old library")
    # A smash swung at a third of its speed leaves the smash's >= 12 m/s range.
    slow = dataclasses.replace(variations("forehand_smash")[0], speed_scale=0.3)
    bad = LibraryEntry("forehand_smash_slow", "test", 0, lambda pm: plan_stroke(pm, slow))
    with pytest.raises(BuildError, match="forehand_smash_slow: paddle .* m/s at contact"):
        build_library(out, [two_entries[1], bad])
    assert [p.name for p in tmp_path.iterdir()] == ["motions"]
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
