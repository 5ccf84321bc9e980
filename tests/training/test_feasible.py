"""The feasible stroke library (training.motions.feasible): the recording resampled with the contact on a
frame (hand-computed times), the inverse-dynamics gate against a body that stands (nothing missing) and a
body with no foot down (all of m g missing), the shipped library's clips passing it, replayed in place by
the whole-body controller without a fall, and the whole-body player's library built from it."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from sim_backend.skill.motion_clip import load_clip
from sim_backend.skill.reference import DEFAULT_MOTIONS, StrokeLibrary
from sim_backend.wbc.clip_play import play_clip
from sim_backend.wbc.stance import FEASIBLE_MOTIONS, is_feasible, paced_library, whole_body_library
from sim_backend.world.humanoid import PlayerConfig
from training.motions.feasible import GATE_P95, MAX_SLIDE_M, inverse_dynamics_gap, resample


def test_the_recording_is_resampled_at_the_clip_rate_with_the_contact_on_a_frame() -> None:
    clip = load_clip(DEFAULT_MOTIONS / "forehand_drive_02.npz")  # 120 fps, contact at frame 65
    dt = 1 / 240
    times = np.arange(400) * dt
    rec = np.zeros((400, 38))
    rec[:, 0] = 2.0 * times  # a coordinate moving at 2 m/s
    rec[:, 3] = 1.0  # identity root rotation
    q, frame, t0 = resample(clip, rec, dt, pace=0.8)
    # Played at 0.8 the contact comes at 65 / 96 s = 0.677083 s; frames every 1/120 s put frame 81 at
    # 0.675 s, so the grid starts 0.677083 - 0.675 = 0.0020833 s in and the contact is frame 81.
    assert frame == 81
    assert t0 == pytest.approx(65 / 96 - 81 / 120)
    assert q[frame, 0] == pytest.approx(2.0 * 65 / 96)
    assert q[0, 0] == pytest.approx(2.0 * t0)
    assert np.allclose(np.diff(q[:, 0]), 2.0 / 120)
    assert len(q) == int((399 * dt - t0) * 120) + 1


def test_the_gate_finds_nothing_missing_for_a_body_standing_and_all_of_its_weight_with_no_foot_down() -> None:
    ready = load_clip(DEFAULT_MOTIONS / "ready.npz")
    standing = inverse_dynamics_gap(ready)
    assert standing.force_p95 < 1e-6 and standing.torque_frames_over == 0
    # The ready pose held still with both feet marked in the air: nothing can hold the body up, so
    # the whole weight, 1.0 m g, is missing at every frame.
    still = np.repeat(ready.qpos[:1], ready.n_frames, axis=0)
    floating = inverse_dynamics_gap(
        replace(ready, qpos=still, foot_contact=np.zeros_like(ready.foot_contact))
    )
    assert floating.force_p95 == pytest.approx(1.0, abs=1e-6)


@pytest.fixture(scope="module")
def manifest() -> dict:
    return json.loads((FEASIBLE_MOTIONS / "manifest.json").read_text())


def test_the_shipped_library_lists_only_clips_that_pass_the_gate(manifest: dict) -> None:
    assert manifest["clips"], "the feasible library is empty"
    for entry in manifest["clips"]:
        gate = manifest["sources"][entry["name"]].get("gate")
        if entry["contact_frame"] >= 0:
            assert gate["passed"] and gate["force_p95"] <= GATE_P95, entry["name"]
    # Recomputed here on three clips of different skills (the gate's own numbers, not the manifest's).
    for name in ("backhand_drive_00", "forehand_push_05", "forehand_drive_04"):
        if any(e["name"] == name for e in manifest["clips"]):
            gap = inverse_dynamics_gap(load_clip(FEASIBLE_MOTIONS / f"{name}.npz"))
            assert gap.passed, (name, gap)


@pytest.mark.parametrize(
    "name", ["backhand_drive_05", "forehand_drive_04", "backhand_push_07", "forehand_smash_03"]
)
def test_a_feasible_clip_replayed_in_place_stands_with_its_feet_down(name: str, manifest: dict) -> None:
    if not any(e["name"] == name for e in manifest["clips"]):
        pytest.fail(f"{name} is not in the feasible library")
    clip = load_clip(FEASIBLE_MOTIONS / f"{name}.npz")
    assert np.all(clip.foot_contact)
    r = play_clip(clip)
    assert not r.fell
    assert r.foot_slide_m <= MAX_SLIDE_M
    assert r.paddle_error_m < 0.02  # at the exact contact step, against the recorded paddle
    assert r.max_root_residual < 1e-6


def test_the_whole_body_player_plays_feasible_strokes_and_paces_only_the_authored_ones() -> None:
    authored = StrokeLibrary.load(config=PlayerConfig())
    lib = whole_body_library(authored)
    assert is_feasible(lib.ready)
    for skill, strokes in lib.strokes.items():
        assert strokes and all(is_feasible(s) for s in strokes), skill
    paced = paced_library(lib, {"forehand_drive": 0.5, "forehand_smash": 0.5})
    fd, fd_paced = lib.strokes["forehand_drive"][0], paced.strokes["forehand_drive"][0]
    assert fd_paced.contact_s == fd.contact_s  # already at the pace the body held
    sm = authored.strokes["forehand_smash"][0]
    sm_paced = paced_library(authored, {"forehand_smash": 0.5}).strokes["forehand_smash"][0]
    assert sm_paced.contact_s == pytest.approx(2 * sm.contact_s)


def test_the_feasible_smash_is_the_fastest_stroke(manifest: dict) -> None:
    """The re-authored smash (WHOLE_BODY_SMASH): its paddle at the contact frame, measured on the shipped
    clips' own paddle velocities, reaches 10 m/s and is faster at the median than every other skill's."""
    speeds: dict[str, list[float]] = {}
    for e in manifest["clips"]:
        clip = load_clip(FEASIBLE_MOTIONS / e["file"])
        if clip.contact_frame >= 0:
            speeds.setdefault(clip.skill, []).append(
                float(np.linalg.norm(clip.paddle_vel[clip.contact_frame]))
            )
    smash = speeds.pop("forehand_smash")
    assert len(smash) >= 10 and max(smash) >= 10.0
    assert all(np.median(smash) > np.median(v) for v in speeds.values())


def test_a_build_that_keeps_the_library_adds_only_the_new_sources(tmp_path) -> None:
    """`keep`: the clips already built stay byte for byte (not recorded again), the new source is filtered
    and listed beside them, each clip saying which build made it."""
    import shutil

    from training.motions.feasible import build_feasible, reach_stroke

    shipped = json.loads((FEASIBLE_MOTIONS / "manifest.json").read_text())
    out = tmp_path / "feasible"
    out.mkdir()
    ready = next(c for c in shipped["clips"] if c["name"] == "ready")
    shutil.copy2(FEASIBLE_MOTIONS / ready["file"], out / ready["file"])
    (out / "manifest.json").write_text(
        json.dumps(
            shipped | {"clips": [ready], "sources": {"ready": shipped["sources"]["ready"]}, "build": 1}
        )
    )
    before = (out / ready["file"]).read_bytes()
    name = "backhand_push_reach_00"
    manifest = build_feasible(DEFAULT_MOTIONS, out, names=[name], keep=True)
    assert (out / ready["file"]).read_bytes() == before
    assert {c["name"]: c["build"] for c in manifest["clips"]} == {"ready": 1, name: 2}
    assert set(manifest["sources"]) == {"ready", name} and manifest["build"] == 2
    # The reaching push: its contact 0.22 m to the right of the authored push's (the feet where they are).
    clip, authored = reach_stroke(name), load_clip(DEFAULT_MOTIONS / "backhand_push_00.npz")
    side = clip.paddle_pos[clip.contact_frame][1] - authored.paddle_pos[authored.contact_frame][1]
    assert side == pytest.approx(-0.22 - (-0.07), abs=0.02)  # the authored _00 is at -0.07
