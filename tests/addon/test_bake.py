"""Baking: bones, paddles and ball follow the recording's own arrays; contacts land on exact sub-frames.

Reference numbers are the recording's arrays and events and the table's dimensions; Blender's
evaluated world matrices (after frame_set) are what is compared, never the add-on's intermediate
results.
"""

from __future__ import annotations

import importlib
from pathlib import Path

import bpy
import numpy as np
import pytest
from mathutils import Quaternion

from tests.addon.helpers import bake_strips, baked_action, load, simulate_file

TOL_M = 1e-4
SLOTTED = bpy.app.version >= (4, 4, 0)  # slotted Actions; before, the bake writes an Action per object


def _bake(scene, path: Path, fps: int = 60) -> None:
    scene.render.fps, scene.render.fps_base = fps, 1.0
    scene.tabletennis.recording_path = str(path)
    assert bpy.ops.tabletennis.bake() == {"FINISHED"}, scene.tabletennis.status


def _goto(scene, rec, t: float) -> float:
    """Set the scene to recording time t (frame_start 1) and return the frame."""
    fps = scene.render.fps / scene.render.fps_base
    frame = 1 + (t - rec.time[0]) * fps
    scene.frame_set(int(np.floor(frame)), subframe=float(frame - np.floor(frame)))
    return frame


def _contact_times(rec) -> np.ndarray:
    return np.array([e["t"] for e in rec.events if e["kind"] in ("hit", "bounce", "net", "floor")])


def _samples_away_from_contacts(rec, fps: float, step: int) -> list[int]:
    """Sample indices (every `step`-th) not replaced by a contact key (those are within 0.02 frames)."""
    contacts = _contact_times(rec)
    out = []
    for k in range(0, rec.n_frames, step):
        if contacts.size == 0 or np.min(np.abs(contacts - rec.time[k])) * fps >= 0.02:
            out.append(k)
    return out


def _rot(obj_matrix) -> np.ndarray:
    m = np.array(obj_matrix)[:3, :3]
    return m / np.linalg.norm(m, axis=0)


def test_bones_follow_the_recorded_bodies(scene, humanoid_recording: Path) -> None:
    rec = load(humanoid_recording)
    _bake(scene, humanoid_recording)
    arm = next(o for o in scene.objects if o.type == "ARMATURE")
    names = rec.meta["players"][0]["body_names"]
    assert len(names) == 15
    bone_rot0 = {}
    for k in [0, *_samples_away_from_contacts(rec, 60, 9)]:
        _goto(scene, rec, rec.time[k])
        for b, name in enumerate(names):
            pb = arm.pose.bones[name]
            head = np.array(arm.matrix_world @ pb.head)
            assert np.abs(head - rec.body_pos[0, k, b]).max() < TOL_M, (name, k)
            # The bone turns exactly as its body does: R_bone(t) R_bone(0)^T = B(t) B(0)^T.
            bone = _rot(arm.matrix_world @ pb.matrix)
            body = np.array(Quaternion(rec.body_quat[0, k, b]).to_matrix())
            if k == 0:
                bone_rot0[name] = (bone, body)
            b0_bone, b0_body = bone_rot0[name]
            assert np.abs(bone @ b0_bone.T - body @ b0_body.T).max() < 1e-4, (name, k)


def test_ball_and_paddles_follow_the_recording(scene, rally_recording: Path) -> None:
    rec = load(rally_recording)
    _bake(scene, rally_recording)
    ball = scene.objects["TT Ball"]
    paddles = [scene.objects[f"TT Paddle {p}"] for p in range(2)]
    checked = _samples_away_from_contacts(rec, 60, 5)
    assert len(checked) > rec.n_frames / 6
    for k in checked:
        _goto(scene, rec, rec.time[k])
        assert np.abs(np.array(ball.matrix_world.translation) - rec.ball_pos[k]).max() < TOL_M, k
        for p, paddle in enumerate(paddles):
            assert np.abs(np.array(paddle.matrix_world.translation) - rec.paddle_pos[p, k]).max() < TOL_M
            expected = np.array(Quaternion(rec.paddle_quat[p, k]).to_matrix())
            assert np.abs(_rot(paddle.matrix_world) - expected).max() < 1e-4


@pytest.mark.parametrize("fps", [24, 30, 60])
def test_ball_touches_table_and_paddle_at_contacts(scene, rally_recording: Path, fps: int) -> None:
    rec = load(rally_recording)
    _bake(scene, rally_recording, fps)
    table = rec.meta["arena"]["table"]["surface_z_m"]
    radius = rec.meta["arena"]["ball"]["radius_m"]
    blade = rec.meta["arena"]["paddle"]["blade_half_thickness_m"]
    ball = scene.objects["TT Ball"]
    bounces = [e for e in rec.events if e["kind"] == "bounce"]
    hits = [e for e in rec.events if e["kind"] == "hit"]
    assert len(bounces) >= 3 and len(hits) >= 3
    for e in bounces:
        _goto(scene, rec, e["t"])
        assert abs(ball.matrix_world.translation.z - (table + radius)) < TOL_M
        assert np.abs(np.array(ball.matrix_world.translation)[:2] - e["pos"][:2]).max() < TOL_M
    for e in hits:
        _goto(scene, rec, e["t"])
        paddle = scene.objects[f"TT Paddle {e['player']}"]
        normal = _rot(paddle.matrix_world)[:, 2]
        gap = np.dot(
            np.array(ball.matrix_world.translation) - np.array(paddle.matrix_world.translation), normal
        )
        # The ball's centre sits one radius plus half a blade off the paddle's face.
        assert abs(abs(gap) - (radius + blade)) < 2e-4, e


def _bake_actions_in_use(scene) -> set:
    """The bake's Actions: every one in the file is played by a bake track, one in all (slotted) or one
    per object; none is an object's active Action (that layer is the animator's)."""
    bakes = {a for a in bpy.data.actions if a.get("tts_bake")}
    used = [baked_action(o) for o in scene.objects if baked_action(o) is not None]
    assert bakes == set(used)
    assert len(bakes) == (1 if SLOTTED else len(used))
    assert not any(o.animation_data.action in bakes for o in scene.objects if o.animation_data)
    return bakes


def test_one_action_with_a_slot_per_object_on_a_track_with_a_strip_per_point(
    scene, humanoid_recording: Path
) -> None:
    _bake(scene, humanoid_recording)
    rec = load(humanoid_recording)
    animated = [o for o in scene.objects if baked_action(o) is not None]
    assert {"TT Ball", "TT Paddle 0", "TT Paddle 1"} <= {o.name for o in animated}
    assert _bake_actions_in_use(scene) == {baked_action(o) for o in animated}
    arm = next(o for o in animated if o.type == "ARMATURE")
    # One strip per point from the first frame to the last; each ends 0.01 frames before its point's last
    # sample and the next begins on the following one (60 fps / 120 Hz = half a frame on), so none spans
    # the jump between.
    ends = sum(e["kind"] in ("point", "let", "void") for e in rec.events)
    strips = bake_strips(arm)
    assert len(strips) in (ends, ends + 1)  # the last point's strip runs to the recording's end
    assert strips[0].frame_start == pytest.approx(scene.frame_start)
    assert strips[-1].frame_end == pytest.approx(scene.frame_end, abs=1.0)
    gap = 60 / rec.meta["rate_hz"] + 0.01
    assert all(
        b.frame_start - a.frame_end == pytest.approx(gap, abs=1e-3)
        for a, b in zip(strips, strips[1:], strict=False)
    )
    if SLOTTED:
        (action,) = {baked_action(o) for o in animated}
        slots = {bake_strips(o)[0].action_slot for o in animated}
        assert len(slots) == len(animated) == len(action.slots)
        fcurves = action.layers[0].strips[0].channelbag(bake_strips(arm)[0].action_slot).fcurves
    else:  # Blender 4.2 / 4.3: an Action of its own per object
        fcurves = baked_action(arm).fcurves
    # 15 bones x 4 quaternion channels + the pelvis's location.
    assert len(fcurves) == 15 * 4 + 3


def test_markers_and_score_text(scene, rally_recording: Path) -> None:
    rec = load(rally_recording)
    scene.timeline_markers.new("my marker", frame=3)
    _bake(scene, rally_recording)
    markers = [m.name for m in scene.timeline_markers]
    for kind in ("hit", "bounce", "point"):
        assert sum(n.startswith(kind) for n in markers) == sum(e["kind"] == kind for e in rec.events), kind
    assert "my marker" in markers
    # A hit's marker names the skill and the landing target its strategy chose.
    aimed = next(e for e in rec.events if e["kind"] == "hit" and e.get("target") and e.get("skill"))
    x, y = aimed["target"]
    assert f"hit P{aimed['player']} {aimed['skill']} -> ({x:.2f}, {y:.2f})" in markers
    # A humanoid may play another stroke than the one asked for (its hit event says which): the marker names
    # the stroke played. The same recording with that hit's stroke changed by hand, baked again.
    edited = rally_recording.with_name("played_other.npz")
    other = "backhand_push" if aimed["skill"] != "backhand_push" else "forehand_drive"
    aimed.update(played=other, why="its stance was out of reach")
    importlib.import_module("sim_backend.io.recording").save_recording(rec, edited)
    _bake(scene, edited)
    names = [m.name for m in scene.timeline_markers]
    assert f"hit P{aimed['player']} {other} -> ({x:.2f}, {y:.2f})" in names
    assert f"hit P{aimed['player']} {aimed['skill']} -> ({x:.2f}, {y:.2f})" not in names
    _bake(scene, rally_recording)
    points = [e for e in rec.events if e["kind"] == "point"]
    assert points
    texts = [o for o in scene.objects if o.type == "FONT"]
    for i, e in enumerate([None, *points]):
        t = rec.time[0] + 0.01 if e is None else e["t"] + 0.05
        _goto(scene, rec, t)
        shown = [o.data.body for o in texts if not o.hide_render]
        expected = "0 - 0" if e is None else f"{e['score'][0]} - {e['score'][1]}"
        assert shown == [expected], (i, shown)


def test_cooperative_rallies_show_no_score(scene, rally_recording: Path, tmp_path: Path) -> None:
    _bake(scene, rally_recording)  # a match: its score is shown
    assert any(o.type == "FONT" for o in scene.objects)
    path = simulate_file(scene, tmp_path / "coop.npz", mode="rally", points=1, seed=4)
    _bake(scene, path)
    assert not any(o.type == "FONT" for o in scene.objects)  # the match's score text is gone too


def test_rebake_replaces_only_its_own_bake(scene, rally_recording: Path, humanoid_recording: Path) -> None:
    cube = bpy.data.objects.new("user cube", bpy.data.meshes.new("user mesh"))
    scene.collection.objects.link(cube)
    cube.keyframe_insert("location", frame=1)
    user_action = cube.animation_data.action
    scene.timeline_markers.new("user marker", frame=5)
    _bake(scene, rally_recording)
    n_objects, n_actions = len(scene.objects), len(_bake_actions_in_use(scene))
    _bake(scene, rally_recording)
    assert len(scene.objects) == n_objects
    assert len(_bake_actions_in_use(scene)) == n_actions
    _bake(scene, humanoid_recording)  # a different match: a body appears, the score changes
    _bake_actions_in_use(scene)
    assert cube.name in scene.objects and cube.animation_data.action == user_action
    assert user_action.name in bpy.data.actions
    assert [m.name for m in scene.timeline_markers].count("user marker") == 1
    assert sum(o.type == "ARMATURE" for o in scene.objects) == 1


def test_an_animators_key_over_the_bake_survives_a_rebake(scene, rally_recording: Path) -> None:
    """The animator keys the ball in its own layer (the active Action, combined with the bake): the key
    is still there after a re-bake and the ball is where the edit put it."""
    _bake(scene, rally_recording)
    ball = scene.objects["TT Ball"]
    frame = scene.frame_start + 20
    scene.frame_set(frame)
    baked_z = ball.matrix_world.translation.z
    assert ball.animation_data.action is None and ball.animation_data.action_blend_type == "COMBINE"
    ball.location = (0.0, 0.0, 0.25)
    ball.keyframe_insert("location", frame=frame)
    edits = ball.animation_data.action
    assert edits is not None and not edits.get("tts_bake")
    scene.frame_set(frame + 1)
    scene.frame_set(frame)
    edited_z = ball.matrix_world.translation.z
    assert abs(edited_z - baked_z) > 0.05  # the edit shows
    _bake(scene, rally_recording)
    assert ball.animation_data.action == edits and edits.name in bpy.data.actions
    scene.frame_set(frame + 1)
    scene.frame_set(frame)
    assert ball.matrix_world.translation.z == pytest.approx(edited_z, abs=1e-5)  # and still does


def test_the_users_things_named_like_the_addons_keep_their_names_places_and_looks(
    scene, rally_recording: Path
) -> None:
    """A user's "TT Ball", "TT Table" material and "Table Tennis" collection: the add-on makes its own
    beside them (found again by its tag on a re-bake), and never renames, moves, keys or uses them."""
    ball = bpy.data.objects.new("TT Ball", bpy.data.meshes.new("user ball mesh"))
    ball.location = (3.0, 2.0, 1.0)
    scene.collection.objects.link(ball)
    green = bpy.data.materials.new("TT Table")
    green.diffuse_color = (0.0, 1.0, 0.0, 1.0)
    own = bpy.data.collections.new("Table Tennis")
    scene.collection.children.link(own)
    assert bpy.ops.tabletennis.create_arena() == {"FINISHED"}
    _bake(scene, rally_recording)
    _bake(scene, rally_recording)
    ours = [o for o in scene.objects if o.get("tts_role") == "ball"]
    assert len(ours) == 1 and ours[0] != ball and ours[0].name.startswith("TT Ball.")
    assert baked_action(ours[0]) is not None
    assert ball.name == "TT Ball" and tuple(ball.location) == (3.0, 2.0, 1.0) and ball.animation_data is None
    assert green.name == "TT Table" and tuple(green.diffuse_color) == (0.0, 1.0, 0.0, 1.0)
    table = next(o for o in scene.objects if o.get("tts_role") == "arena_table")
    assert green not in list(table.data.materials)
    assert own.name == "Table Tennis" and len(own.all_objects) == 0
