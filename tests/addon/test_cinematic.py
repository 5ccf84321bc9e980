"""Cuts, framing and the look: no jump inside a strip, a cut marker at each point's first frame, framed
cameras that keep both players and the ball in frame, a lit world, the ball's trail, Render Rally and
Frame Hit.

Reference numbers: the recording's own arrays and events (the players' jump back to their ready stance
found as the largest step between a rally's end and the next serve), positions projected through the
scene camera by Blender's `world_to_camera_view`, and the walking and footwork speeds below.
"""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np
import pytest
from bpy_extras.object_utils import world_to_camera_view

from tests.addon.helpers import bake_strips, load

FPS = 30
# A root may move at most this fast between two frames of one strip: a brisk walk is 1.4-2 m/s and a table
# tennis player's fastest side step or lunge about 3-4 m/s (the simulated humanoid's measured 3.3 m/s); the
# jump back to the ready stance between points is 0.5-1.4 m in one sample, 60-170 m/s.
MAX_ROOT_SPEED_MPS = 4.0
TELEPORT_M = 0.2  # a step this long between two samples is a jump, not motion


def _frame(rec, t: float) -> float:
    return 1 + (t - rec.time[0]) * FPS


def _bake(scene, path: Path, **settings) -> None:
    scene.render.fps, scene.render.fps_base = FPS, 1.0
    scene.render.resolution_x, scene.render.resolution_y = 480, 270
    s = scene.tabletennis
    for key, value in settings.items():
        setattr(s, key, value)
    s.recording_path = str(path)
    assert bpy.ops.tabletennis.create_arena() == {"FINISHED"}
    assert bpy.ops.tabletennis.bake() == {"FINISHED"}, s.status


def _reset_samples(rec) -> list[int]:
    """Per serve after a rally's end: the sample where players and ball jump (the largest summed step of
    the ball, the paddles and the humanoids' pelvises between the rally's end and the serve)."""
    roots = [rec.ball_pos, *rec.paddle_pos]
    for p, info in enumerate(rec.meta["players"]):
        if info["body_names"]:
            roots.append(rec.body_pos[p, :, info["body_names"].index("pelvis")])
    step = sum(np.linalg.norm(np.diff(r, axis=0), axis=1) for r in roots)
    out, ended = [], None
    for e in rec.events:
        if e["kind"] in ("point", "let", "void"):
            ended = e["t"]
        elif e["kind"] == "serve" and ended is not None:
            window = np.flatnonzero((rec.time[1:] > ended) & (rec.time[1:] <= e["t"] + 1e-6))
            k = window[np.argmax(step[window])]
            assert step[k] > TELEPORT_M, "no jump between the points"
            out.append(int(k + 1))
            ended = None
    return out


def _cut_frames(rec) -> list[int]:
    """The first whole frame showing each point: 1, then the first at or after each jump's sample."""
    return [1] + [int(np.ceil(_frame(rec, rec.time[k]) - 1e-6)) for k in _reset_samples(rec)]


def _in_play(rec) -> list[tuple[float, float]]:
    """(serve, rally end) times of each rally."""
    out, start = [], None
    for e in rec.events:
        if e["kind"] == "serve":
            start = e["t"]
        elif e["kind"] in ("point", "let", "void") and start is not None:
            out.append((start, e["t"]))
            start = None
    return out


def _in_frame(scene, points) -> np.ndarray:
    """Each world point's (x, y, depth) in the scene camera's view; inside the frame: 0..1, 0..1, > 0."""
    return np.array([tuple(world_to_camera_view(scene, scene.camera, p)) for p in points])


def _seen(scene, rec, frame: int, players: tuple[int, ...], half: float = 0.0) -> list:
    """World positions to keep in frame at `frame`: the players' bones (humanoid) or paddles, and the
    ball while in play (with `half` -1 or 1: only while on that half, x < 0 or x > 0)."""
    out = []
    for p in players:
        arm = next((o for o in scene.objects if o.get("tts_role") == f"rig_{p}"), None)
        if arm is not None:
            out += [arm.matrix_world @ pb.head for pb in arm.pose.bones]
        else:
            out.append(scene.objects[f"TT Paddle {p}"].matrix_world.translation.copy())
    t = rec.time[0] + (frame - 1) / FPS
    ball = scene.objects["TT Ball"].matrix_world.translation.copy()
    if any(a <= t <= b for a, b in _in_play(rec)) and ball.x * half >= 0:
        out.append(ball)
    return out


def test_no_jump_inside_a_strip_and_a_cut_marker_at_each_points_first_frame(
    scene, playing_humanoid_recording: Path
) -> None:
    rec = load(playing_humanoid_recording)
    _bake(scene, playing_humanoid_recording)
    cuts = _cut_frames(rec)
    assert len(cuts) >= 2
    markers = sorted((m.frame, m.name, m.camera) for m in scene.timeline_markers if m.name.startswith("cut"))
    assert [f for f, _, _ in markers] == cuts
    assert [n for _, n, _ in markers] == [f"cut point {k + 1}" for k in range(len(cuts))]
    assert all(cam is not None and cam.type == "CAMERA" for _, _, cam in markers)
    arm = next(o for o in scene.objects if o.get("tts_role") == "rig_0")
    strips = bake_strips(arm)
    assert len(strips) == len(cuts)
    assert [int(np.ceil(s.frame_start - 1e-6)) for s in strips] == cuts
    pelvis = arm.pose.bones["pelvis"]
    steps, across = [], []
    for k, strip in enumerate(strips):
        last = cuts[k + 1] - 1 if k + 1 < len(cuts) else int(np.floor(strip.frame_end + 1e-6))
        where = []
        for f in range(cuts[k], last + 1):
            scene.frame_set(f)
            where.append(np.array(arm.matrix_world @ pelvis.head))
        steps.append(np.linalg.norm(np.diff(where, axis=0), axis=1).max())
        if k + 1 < len(cuts):
            scene.frame_set(cuts[k + 1])
            across.append(np.linalg.norm(np.array(arm.matrix_world @ pelvis.head) - where[-1]))
    assert max(steps) <= MAX_ROOT_SPEED_MPS / FPS, steps
    assert max(across) > 0.3, across  # the jumps are there, at the cuts
    # At (sub-frame) times around each jump: the point's last sample, then the next point's first.
    names = rec.meta["players"][0]["body_names"]
    for k in _reset_samples(rec):
        for sample in (k - 1, k):
            frame = _frame(rec, rec.time[sample])
            scene.frame_set(int(frame), subframe=frame - int(frame))
            want = rec.body_pos[0, sample, names.index("pelvis")]
            assert np.abs(np.array(arm.matrix_world @ pelvis.head) - want).max() < 1e-3, sample


@pytest.mark.parametrize("preset", ["FRAME_SIDE", "FRAME_SERVER"])
def test_framed_cameras_keep_both_players_and_the_ball_in_frame(
    scene, playing_humanoid_recording: Path, preset: str
) -> None:
    rec = load(playing_humanoid_recording)
    _bake(scene, playing_humanoid_recording, camera_rig=preset)
    serves = [e for e in rec.events if e["kind"] == "serve"]
    cuts = _cut_frames(rec)
    cameras = set()
    for frame in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(frame)
        view = _in_frame(scene, _seen(scene, rec, frame, (0, 1)))
        assert (view[:, 2] > 0).all() and (view[:, :2] >= 0).all() and (view[:, :2] <= 1).all(), frame
        cameras.add(scene.camera.name)
        point = int(np.searchsorted(cuts, frame, side="right") - 1)
        if preset == "FRAME_SERVER":  # behind the point's server: beyond its end of the table
            side = -1.0 if serves[point]["player"] == 0 else 1.0
            assert scene.camera.matrix_world.translation.x * side > 1.37, frame
    if preset == "FRAME_SERVER" and len({e["player"] for e in serves}) == 2:
        assert len(cameras) == 2  # the cut markers switch ends


def test_close_framing_keeps_its_player_and_the_ball_on_its_half_in_frame(
    scene, playing_humanoid_recording: Path
) -> None:
    rec = load(playing_humanoid_recording)
    _bake(scene, playing_humanoid_recording, camera_rig="FRAME_PLAYER", camera_player=0)
    for frame in range(scene.frame_start, scene.frame_end + 1, 2):
        scene.frame_set(frame)
        view = _in_frame(scene, _seen(scene, rec, frame, (0,), half=-1.0))  # the far half's ball may leave
        assert (view[:, 2] > 0).all() and (view[:, :2] >= 0).all() and (view[:, :2] <= 1).all(), frame
    rig = next(o for o in scene.objects if o.get("tts_role") == "rig_0")
    scene.frame_set(1)
    # Closer than the broadcast view: the player's height fills more than half the frame.
    heads = _in_frame(scene, [rig.matrix_world @ pb.head for pb in rig.pose.bones])
    assert np.ptp(heads[:, 1]) > 0.5


def test_a_lit_world_only_where_the_scene_has_none_or_when_asked(scene) -> None:
    assert scene.world is None
    assert bpy.ops.tabletennis.create_arena() == {"FINISHED"}
    world = scene.world
    assert world is not None and world.get("tts_role") == "world"
    assert min(world.color) > 0.2  # Workbench and the viewport: a lit grey
    background = world.node_tree.nodes["Background"]
    assert background.inputs["Strength"].default_value > 0
    assert min(background.inputs["Color"].default_value[:3]) > 0.2
    assert any(o.get("tts_role") == "light_sun" for o in scene.objects)
    assert scene.objects["TT Floor"].get("tts_role") == "arena_floor"
    mine = bpy.data.worlds.new("My World")
    scene.world = mine
    assert bpy.ops.tabletennis.create_arena() == {"FINISHED"}
    assert scene.world == mine  # the user's own world is left alone
    scene.tabletennis.use_addon_world = True
    assert bpy.ops.tabletennis.create_arena() == {"FINISHED"}
    assert scene.world == world
    assert "My World" in bpy.data.worlds and mine.use_fake_user  # kept in the file


def test_the_ball_trail_follows_its_path_and_starts_again_at_each_point(scene, rally_recording: Path) -> None:
    rec = load(rally_recording)
    _bake(scene, rally_recording, ball_scale=2.0)
    ball = scene.objects["TT Ball"]
    trail = sorted(
        (o for o in scene.objects if o.get("tts_role", "").startswith("ball_trail_")), key=lambda o: o.name
    )
    assert len(trail) == 6
    assert tuple(ball.scale) == pytest.approx((2.0,) * 3)
    assert [o.scale[0] for o in trail] == pytest.approx([2.0 * (1 - j / 8) for j in range(1, 7)])
    contacts = np.array([e["t"] for e in rec.events if e["kind"] in ("hit", "bounce", "net", "floor")])
    (first_serve, first_end), *_ = _in_play(rec)
    checked = 0
    for frame in range(int(_frame(rec, first_serve)) + 3, int(_frame(rec, first_end)), 3):
        t = rec.time[0] + (frame - 1) / FPS
        if np.min(np.abs(contacts - t)) < 0.07:  # the keyed path bends at contacts: away from them
            continue
        scene.frame_set(frame)
        for j, ghost in enumerate(trail, start=1):
            want = [np.interp(t - j / 120, rec.time, rec.ball_pos[:, i]) for i in range(3)]
            assert np.abs(np.array(ghost.matrix_world.translation) - want).max() < 1e-4, (frame, j)
        checked += 1
    assert checked > 5
    for cut in _cut_frames(rec)[1:]:
        scene.frame_set(cut)
        for ghost in trail:  # on the ball, not strung back across the jump
            assert (ghost.matrix_world.translation - ball.matrix_world.translation).length < 1e-4
    scene.tabletennis.ball_trail = False
    assert bpy.ops.tabletennis.bake() == {"FINISHED"}
    assert not any(o.get("tts_role", "").startswith("ball_trail_") for o in scene.objects)


def test_render_rally_renders_exactly_that_rallys_frames(
    scene, rally_recording: Path, tmp_path: Path
) -> None:
    rec = load(rally_recording)
    _bake(scene, rally_recording)
    s = scene.tabletennis
    s.render_path = str(tmp_path) + "/"
    scene.render.resolution_x, scene.render.resolution_y = 32, 18
    cuts = _cut_frames(rec)
    assert len(cuts) >= 2
    assert bpy.ops.tabletennis.render_rally(rally=2) == {"FINISHED"}
    last = cuts[2] - 1 if len(cuts) > 2 else int(np.floor(_frame(rec, rec.time[-1]) + 1e-6))
    assert sorted(p.name for p in tmp_path.glob("frame_*.png")) == [
        f"frame_{f:04d}.png" for f in range(cuts[1], last + 1)
    ]
    with pytest.raises(RuntimeError, match="the recording has"):
        bpy.ops.tabletennis.render_rally(rally=len(cuts) + 1)


def test_frame_hit_sets_the_window_and_tightens_the_framing(scene, playing_humanoid_recording: Path) -> None:
    rec = load(playing_humanoid_recording)
    _bake(scene, playing_humanoid_recording)
    hits = [e for e in rec.events if e["kind"] == "hit"]
    index = next(i for i, e in enumerate(hits) if e["player"] == 0)
    t = hits[index]["t"]
    scene.frame_set(int(round(_frame(rec, t))))
    hit_at = np.array(hits[index]["pos"])
    wide = np.linalg.norm(np.array(scene.camera.matrix_world.translation) - hit_at)
    assert bpy.ops.tabletennis.frame_hit(hit_index=index) == {"FINISHED"}
    assert scene.frame_current == int(round(_frame(rec, t)))
    assert scene.frame_start >= int(np.ceil(_frame(rec, t - 0.6) - 1e-6))
    assert scene.frame_end <= int(np.floor(_frame(rec, t + 0.4) + 1e-6))
    assert scene.frame_end - scene.frame_start >= 0.4 * FPS
    tight = np.linalg.norm(np.array(scene.camera.matrix_world.translation) - hit_at)
    assert tight < wide
    for frame in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(frame)
        view = _in_frame(scene, _seen(scene, rec, frame, (0, 1)))
        assert (view[:, 2] > 0).all() and (view[:, :2] >= 0).all() and (view[:, :2] <= 1).all(), frame
    assert bpy.ops.tabletennis.bake() == {"FINISHED"}  # a new bake frames whole points again
    scene.frame_set(int(round(_frame(rec, t))))
    assert np.linalg.norm(np.array(scene.camera.matrix_world.translation) - hit_at) == pytest.approx(wide)


def test_glide_back_leaves_no_jump_and_the_paddle_in_the_hand(
    scene, playing_humanoid_recording: Path
) -> None:
    rec = load(playing_humanoid_recording)
    _bake(scene, playing_humanoid_recording, between_points="GLIDE")
    assert not any(m.name.startswith("cut") for m in scene.timeline_markers)
    arm = next(o for o in scene.objects if o.get("tts_role") == "rig_0")
    pelvis, hand = arm.pose.bones["pelvis"], arm.pose.bones["right_hand"]
    paddles = [scene.objects[f"TT Paddle {p}"] for p in range(2)]
    where, grip, far = [], [], []
    for frame in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(frame)
        where.append(np.array(arm.matrix_world @ pelvis.head))
        grip.append((paddles[0].matrix_world.translation - arm.matrix_world @ hand.head).length)
        far.append(np.array(paddles[1].matrix_world.translation))
    # No jump anywhere, not even between points, for the humanoid's root or the floating player's paddle.
    assert np.linalg.norm(np.diff(where, axis=0), axis=1).max() <= MAX_ROOT_SPEED_MPS / FPS
    cuts = _cut_frames(rec)
    assert max(np.linalg.norm(far[f - 1] - far[f - 2]) for f in cuts[1:]) <= MAX_ROOT_SPEED_MPS / FPS
    assert np.ptp(grip) < 2e-3  # the paddle held as the simulation holds it, through the glide too
    # Each point then starts where the simulation starts it.
    names = rec.meta["players"][0]["body_names"]
    for f in cuts[1:]:
        t = rec.time[0] + (f - 1) / FPS
        want = [np.interp(t, rec.time, rec.body_pos[0, :, names.index("pelvis"), i]) for i in range(3)]
        assert np.abs(where[f - 1] - want).max() < 1e-4, f
