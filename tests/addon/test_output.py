"""Cameras, rendering (Workbench and Cycles on the CPU, tiny frames), USD export and clip export."""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np
import pytest

from tests.addon.helpers import load


def _baked_scene(scene, path: Path) -> None:
    assert bpy.ops.tabletennis.create_arena() == {"FINISHED"}
    scene.tabletennis.recording_path = str(path)
    assert bpy.ops.tabletennis.bake() == {"FINISHED"}


def _pixels(path: Path) -> np.ndarray:
    image = bpy.data.images.load(str(path))
    w, h = image.size
    px = np.empty(w * h * 4, dtype=np.float32)
    image.pixels.foreach_get(px)
    bpy.data.images.remove(image)
    return px.reshape(h, w, 4)


@pytest.mark.parametrize("preset", ["BROADCAST", "SIDE", "BEHIND", "FOLLOW"])
def test_camera_rigs_aim_at_their_target(scene, rally_recording: Path, preset: str) -> None:
    _baked_scene(scene, rally_recording)
    scene.tabletennis.camera_rig = preset
    assert bpy.ops.tabletennis.add_camera() == {"FINISHED"}
    cam = scene.camera
    (track,) = cam.constraints
    assert track.type == "TRACK_TO"
    expected = "TT Ball" if preset == "FOLLOW" else f"TT {preset.title()} Target"
    assert track.target.name == expected
    # The camera's view axis (-z) points at the target.
    bpy.context.view_layer.update()
    view = -np.array(cam.matrix_world)[:3, 2]
    to_target = np.array(track.target.matrix_world.translation - cam.matrix_world.translation)
    assert np.dot(view, to_target / np.linalg.norm(to_target)) > 0.999


@pytest.mark.parametrize(("engine", "size"), [("BLENDER_WORKBENCH", (96, 54)), ("CYCLES", (64, 36))])
def test_rendered_frame_shows_the_table(scene, rally_recording: Path, tmp_path: Path, engine, size) -> None:
    _baked_scene(scene, rally_recording)
    s = scene.tabletennis
    s.camera_rig, s.render_engine, s.render_samples = "SIDE", engine, 2
    s.render_path = str(tmp_path) + "/"
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.frame_set(30)
    assert bpy.ops.tabletennis.render() == {"FINISHED"}
    px = _pixels(tmp_path / "frame_0030.png")
    assert px.shape[:2] == (size[1], size[0])
    rgb = px[..., :3]
    assert rgb.std() > 0.03  # not one flat colour
    # The table's blue top (more blue than red) fills part of the frame.
    blue = (rgb[..., 2] > rgb[..., 0] + 0.05) & (rgb[..., 2] > rgb[..., 1])
    assert blue.mean() > 0.02
    # Above the table, the arena's world: a lit grey, not a black void (Image.pixels run bottom-up).
    assert rgb[-max(2, size[1] // 8) :].mean() > 0.15


def test_render_animation_writes_png_frames_and_a_video(scene, rally_recording: Path, tmp_path: Path) -> None:
    _baked_scene(scene, rally_recording)
    s = scene.tabletennis
    s.render_path = str(tmp_path) + "/"
    scene.render.resolution_x, scene.render.resolution_y = 48, 28
    scene.frame_start, scene.frame_end = 10, 12
    assert bpy.ops.tabletennis.render(animation=True) == {"FINISHED"}
    assert sorted(p.name for p in tmp_path.glob("frame_*.png")) == [
        f"frame_{f:04d}.png" for f in (10, 11, 12)
    ]
    s.render_format = "FFMPEG"
    assert bpy.ops.tabletennis.render(animation=True) == {"FINISHED"}
    (video,) = tmp_path.glob("match_*.mp4")
    assert video.stat().st_size > 1000


def test_usd_export_is_animated(scene, rally_recording: Path, tmp_path: Path) -> None:
    _baked_scene(scene, rally_recording)
    out = tmp_path / "match.usda"
    assert bpy.ops.tabletennis.export_usd(filepath=str(out)) == {"FINISHED"}
    text = out.read_text()
    assert "TT_Ball" in text and "timeSamples" in text
    rec = load(rally_recording)
    fps = scene.render.fps / scene.render.fps_base
    assert f"endTimeCode = {int(np.ceil(1 + (rec.time[-1] - rec.time[0]) * fps))}" in text


def test_clip_export_refuses_a_floating_players_hit(scene, rally_recording: Path, tmp_path: Path) -> None:
    scene.tabletennis.recording_path = str(rally_recording)
    with pytest.raises(RuntimeError, match="hit 0 was played by a floating player"):
        bpy.ops.tabletennis.export_clip(hit_index=0, filepath=str(tmp_path / "clip.npz"))
    assert not (tmp_path / "clip.npz").exists()


def test_clip_export_writes_a_library_clip_of_a_simulated_humanoid_stroke(
    scene, playing_humanoid_recording: Path, tmp_path: Path
) -> None:
    import importlib

    rec = load(playing_humanoid_recording)
    hits = [e for e in rec.events if e["kind"] == "hit"]
    mine = [i for i, e in enumerate(hits) if e["player"] == 0 and e.get("skill")]
    assert mine, "the humanoid touched no ball in this recording"
    scene.tabletennis.recording_path = str(playing_humanoid_recording)
    out = tmp_path / "stroke.npz"
    assert bpy.ops.tabletennis.export_clip(hit_index=mine[0], filepath=str(out)) == {"FINISHED"}
    clip = importlib.import_module("sim_backend.skill.motion_clip").load_clip(out)  # the library's own reader
    hit = hits[mine[0]]
    assert clip.skill == hit["skill"] and clip.fps == rec.meta["rate_hz"]
    # The clip is recentred on player 0's stance; its forward kinematics puts the paddle at the
    # contact frame where the recording's paddle sensor had it, moved by the same shift.
    stance_x = importlib.import_module("sim_backend.world.body_world").stance_x_m(0)
    window = np.flatnonzero((rec.time >= hit["t"] - 0.6) & (rec.time <= hit["t"] + 0.4))
    frame = window[clip.contact_frame]
    shift = rec.qpos[0][window[0], 0:2] - np.array([stance_x, 0.0])
    expected = rec.paddle_pos[0, frame] - np.array([*shift, 0.0])
    np.testing.assert_allclose(clip.paddle_pos[clip.contact_frame], expected, atol=1e-4)
