"""What the animator sets up before and around a bake: shot targets, strategies, presets, bake choices, cameras.

Reference numbers: the table's dimensions (FACTS: 2.74 x 1.525 m, surface at 0.76 m), the recording's
own arrays and events, and hand computations of the rally camera's lag.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import bpy
import numpy as np
import pytest

from tests.addon.helpers import baked_action, load

SURFACE_Z_M = 0.76


def _targets(scene) -> list:
    return [o for o in scene.objects if o.type == "EMPTY" and o.get("tts_role") == "shot_target"]


def test_shot_targets_are_empties_on_the_table_that_simulate_reads(scene, tmp_path: Path) -> None:
    s = scene.tabletennis
    assert bpy.ops.tabletennis.shot_add() == {"FINISHED"}
    assert bpy.ops.tabletennis.shot_add() == {"FINISHED"}
    first, second = s.shots
    assert {o.name for o in _targets(scene)} == {first.target_object.name, second.target_object.name}
    for shot in s.shots:
        assert abs(shot.target_object.location.z - SURFACE_Z_M) < 1e-6
        assert shot.target_object.lock_location[2]
    first.player, first.skill = "0", "forehand_push"
    first.speed, first.arc_m, first.spin = "slow", 0.25, "top"
    first.target_object.location.xy = (0.9, -0.4)  # the animator drags it
    s.player_1.strategy = "random"  # player 1's shot is not played
    s.player_0.normal_noise_rad, s.player_0.speed_noise = 0.05, 0.1
    s.recording_path = str(tmp_path / "shots.npz")
    s.points, s.seed, s.bake_after_simulate = 1, 4, False
    assert bpy.ops.tabletennis.simulate() == {"FINISHED"}, s.status
    rec = load(tmp_path / "shots.npz")
    settings = rec.meta["settings"]
    (sent,) = settings["shots"]  # player 1's shot is not sent: it plays at random
    assert (sent["skill"], sent["player"], sent["speed"], sent["arc_m"], sent["spin"]) == (
        "forehand_push", 0, "slow", 0.25, "top"
    )  # fmt: skip
    assert sent["target"] == pytest.approx([0.9, -0.4], abs=1e-6)
    assert settings["players"][0]["normal_noise_rad"] == pytest.approx(0.05)
    assert settings["players"][0]["speed_noise"] == pytest.approx(0.1)
    strokes = [e for e in rec.events if e["kind"] == "hit" and e["player"] == 0 and e["skill"] is not None]
    assert strokes[0]["skill"] == "forehand_push" and strokes[0]["target"] == pytest.approx(
        [0.9, -0.4], abs=1e-6
    )
    # The Shots panel's results, against the recording's own events: the listed shot's hit and where the
    # ball came down next; the shot that was not sent says so.
    k = rec.events.index(strokes[0])
    assert strokes[0]["shot"] == 0 and strokes[0]["played"] == "forehand_push"
    down = next(e for e in rec.events[k + 1 :] if e["kind"] in ("bounce", "floor", "hit"))
    if down["kind"] == "bounce" and down["side"] == 1:
        miss = math.dist(down["pos"][:2], (0.9, -0.4))
        assert first.result_status == "as planned" and f"landed {miss:.2f} m from the target" in first.result
    else:
        assert first.result_status == "not on the far half"
    assert second.result_status == "not sent" and "not the shot list" in second.result
    planned = int(first.result_status == "as planned")
    assert f"{planned} of 1 listed shots played as planned" in s.status
    # Removing a shot removes its own empty only.
    user_empty = bpy.data.objects.new("user empty", None)
    scene.collection.objects.link(user_empty)
    assert bpy.ops.tabletennis.shot_remove(index=1) == {"FINISHED"}
    assert len(s.shots) == 1 and len(_targets(scene)) == 1 and "user empty" in scene.objects


@pytest.mark.parametrize(
    ("player", "xy", "message"),
    [
        ("0", (-0.8, 0.2), r"Shot 1: target \(-0.80, 0.20\) m is on player 0's own half"),
        ("1", (0.5, 0.0), r"Shot 1: target \(0.50, 0.00\) m is on player 1's own half"),
        ("ANY", (1.5, 0.1), r"Shot 1: target \(1.50, 0.10\) m is off the table"),
        ("ANY", (0.6, -0.8), r"Shot 1: target \(0.60, -0.80\) m is off the table"),
    ],
)
def test_bad_targets_are_reported_and_nothing_is_touched(scene, tmp_path: Path, player, xy, message) -> None:
    s = scene.tabletennis
    bpy.ops.tabletennis.shot_add()
    shot = s.shots[0]
    shot.player = player
    shot.target_object.location.xy = xy
    s.recording_path = str(tmp_path / "never.npz")
    with pytest.raises(RuntimeError, match=message):
        bpy.ops.tabletennis.simulate()
    assert tuple(shot.target_object.location.xy) == pytest.approx(xy)
    assert shot.target_object.name in scene.objects
    assert not (tmp_path / "never.npz").exists()


def test_a_shot_for_the_serve_is_refused_and_a_numbered_one_is_sent(scene, tmp_path: Path) -> None:
    import sys

    props = next(m for name, m in sys.modules.items() if name.endswith(".addon.props"))
    s = scene.tabletennis
    s.recording_path = str(tmp_path / "never.npz")
    bpy.ops.tabletennis.shot_add()
    shot = s.shots[0]
    shot.player = "0"
    shot.target_object.location.xy = (0.9, 0.2)
    shot.hit = 1
    with pytest.raises(RuntimeError, match=re.escape("Shot 1: hit 1 is the serve")):
        bpy.ops.tabletennis.simulate()
    assert not (tmp_path / "never.npz").exists()
    shot.hit = 4
    assert props.settings_request(s)["shots"][0]["hit"] == 4
    shot.hit = 0
    assert props.settings_request(s)["shots"][0]["hit"] is None


def test_missing_target_empty_can_be_placed_again(scene) -> None:
    s = scene.tabletennis
    bpy.ops.tabletennis.shot_add()
    s.shots[0].target_object.location.xy = (1.1, 0.5)
    s.shots[0].target = (1.1, 0.5)
    bpy.data.objects.remove(s.shots[0].target_object)
    assert s.shots[0].target_object is None
    assert bpy.ops.tabletennis.shot_place_target(index=0) == {"FINISHED"}
    assert tuple(s.shots[0].target_object.location) == pytest.approx((1.1, 0.5, SURFACE_Z_M))


def test_a_learned_strategy_plays_with_its_style_and_one_not_installed_is_refused(
    scene, tmp_path: Path, monkeypatch
) -> None:
    import sys

    props = next(
        m for name, m in sys.modules.items() if name.endswith(".addon.props")
    )  # the installed add-on's
    s = scene.tabletennis
    s.points = 2
    s.player_0.strategy = "competitive"
    s.player_0.aggressiveness = 0.5
    s.player_0.limits = True
    s.player_1.strategy = "human-like"
    s.player_1.limits = True
    s.recording_path = str(tmp_path / "learned.npz")
    assert bpy.ops.tabletennis.simulate() == {"FINISHED"}
    request = props.settings_request(s)["players"][0]
    assert request["strategy"] == "competitive" and request["limits"] == "human"
    assert request["aggressiveness"] == pytest.approx(0.5)
    # A learned strategy whose bundle is missing is greyed out and refused by name.
    monkeypatch.setattr(
        props, "AVAILABLE_STRATEGIES", tuple(k for k in props.AVAILABLE_STRATEGIES if k != "cooperative")
    )
    s.player_1.strategy = "cooperative"
    s.recording_path = str(tmp_path / "never.npz")
    with pytest.raises(RuntimeError, match="player 1: .*cooperative.* not installed"):
        bpy.ops.tabletennis.simulate()
    assert not (tmp_path / "never.npz").exists()


def _float_settings(s) -> list:
    """(group, the owner refusals name, property) for every float setting Simulate reads."""
    groups = (
        (s, "Simulation settings"),
        (s.player_0, "player 0"),
        (s.player_1, "player 1"),
        (s.shots[0], "Shot 1"),
    )
    return [
        (group, owner, prop)
        for group, owner in groups
        for prop in group.bl_rna.properties
        if prop.type == "FLOAT" and prop.identifier != "progress"  # the add-on's own output
    ]


def test_every_float_setting_refuses_nan_and_infinity_by_name(scene, tmp_path: Path) -> None:
    """NaN is refused by name before a run; an infinity is clamped by Blender to the property's range
    where it has one (a valid setting), and refused by name where it has none."""
    s = scene.tabletennis
    s.recording_path = str(tmp_path / "never.npz")
    bpy.ops.tabletennis.shot_add()
    settings = _float_settings(s)
    # Rate, serve depth and side, toss height, ball size; 7 per player (height, 4 strategy knobs, 2 noises); a
    # shot's target and arc.
    assert len(settings) == 5 + 2 * 7 + 2
    clamped = 0
    for group, owner, prop in settings:
        default = getattr(group, prop.identifier)
        default = tuple(default) if prop.is_array else default
        for bad, shown in ((math.nan, "nan"), (math.inf, "inf"), (-math.inf, "-inf")):
            setattr(group, prop.identifier, (bad, *default[1:]) if prop.is_array else bad)
            stored = getattr(group, prop.identifier)
            stored = stored[0] if prop.is_array else stored
            bound = prop.hard_max if bad > 0 else prop.hard_min
            if not math.isnan(bad) and abs(bound) < 3.4e38:
                assert stored == pytest.approx(bound), (owner, prop.name, bad)
                clamped += 1
            else:
                with pytest.raises(RuntimeError, match=re.escape(f"{owner}: {prop.name} is {shown}")):
                    bpy.ops.tabletennis.simulate()
            setattr(group, prop.identifier, default)
    assert clamped == 2 * (len(settings) - 1)  # every setting but the shot's target has a range
    assert not (tmp_path / "never.npz").exists()


def test_a_target_empty_at_nan_or_infinity_is_refused_before_a_run(scene, tmp_path: Path) -> None:
    s = scene.tabletennis
    s.recording_path = str(tmp_path / "never.npz")
    bpy.ops.tabletennis.shot_add()
    empty = s.shots[0].target_object
    for bad, shown in ((math.nan, "nan"), (math.inf, "inf"), (-math.inf, "-inf")):
        empty.location.x = bad
        refusal = f"Shot 1: target empty {empty.name!r} is at x, y = {shown}, 0.3; move it onto the table"
        with pytest.raises(RuntimeError, match=re.escape(refusal)):
            bpy.ops.tabletennis.simulate()
    assert not (tmp_path / "never.npz").exists()


def test_export_skill_clip_refuses_a_contact_frame_that_is_not_a_number(scene, tmp_path: Path) -> None:
    for bad, shown in ((math.nan, "nan"), (math.inf, "inf")):
        with pytest.raises(RuntimeError, match=re.escape(f"Export Skill Clip: Contact frame is {shown}")):
            bpy.ops.tabletennis.export_action_clip(contact_frame=bad, filepath=str(tmp_path / "clip.npz"))
    assert not (tmp_path / "clip.npz").exists()


def _arena(scene) -> dict:
    return {o["tts_role"]: o for o in scene.objects if o.get("tts_role", "").startswith("arena_")}


def test_a_bake_makes_again_the_arena_parts_the_user_deleted_and_only_those(
    scene, rally_recording: Path
) -> None:
    s = scene.tabletennis
    s.recording_path = str(rally_recording)
    assert bpy.ops.tabletennis.create_arena() == {"FINISHED"}
    arena = _arena(scene)
    assert len(arena) == 12  # floor, table top, 5 lines, 4 legs, net
    floor = arena["arena_floor"]
    floor.location.z = -0.25  # the user's edit of a part that is still there
    for role in ("arena_table", "arena_net", "arena_leg_2"):
        bpy.data.objects.remove(arena[role])
    assert bpy.ops.tabletennis.bake() == {"FINISHED"}
    assert "added the arena's table, net, missing from the scene (untick Bake > Arena" in s.status
    again = _arena(scene)
    assert set(again) == set(arena) and again["arena_floor"] == floor and floor.location.z == -0.25
    # The table and net as the rules have them: 2.74 x 1.525 m, surface 0.76 m; net 15.25 cm above it.
    table = np.array([again["arena_table"].matrix_world @ v.co for v in again["arena_table"].data.vertices])
    assert np.ptp(table[:, 0]) == pytest.approx(2.74) and np.ptp(table[:, 1]) == pytest.approx(1.525)
    assert table[:, 2].max() == pytest.approx(SURFACE_Z_M)
    net = np.array([v.co for v in again["arena_net"].data.vertices])
    assert net[:, 2].max() == pytest.approx(SURFACE_Z_M + 0.1525)
    n_objects = len(scene.objects)
    assert bpy.ops.tabletennis.bake() == {"FINISHED"}
    assert "added the arena" not in s.status and len(scene.objects) == n_objects
    # Bake > Arena off: nothing is made, and the bake says the table is missing.
    s.bake_arena = False
    bpy.data.objects.remove(again["arena_table"])
    assert bpy.ops.tabletennis.bake() == {"FINISHED"}
    assert "the scene has no table" in s.status and "Create Arena" in s.status
    assert "arena_table" not in _arena(scene)


def test_a_missing_controller_bundle_is_refused_by_name(scene, tmp_path: Path) -> None:
    s = scene.tabletennis
    s.player_0.kind = "humanoid"
    s.player_0.controller = "FILE"
    s.player_0.controller_path = str(tmp_path / "nope.npz")
    s.recording_path = str(tmp_path / "never.npz")
    with pytest.raises(RuntimeError, match="player 0: controller bundle .*nope.npz.* is not a file"):
        bpy.ops.tabletennis.simulate()
    assert not (tmp_path / "never.npz").exists()


def test_a_humanoid_on_the_whole_body_controller_serves_in_blender(scene, tmp_path: Path) -> None:
    # The extension's own wheels (daqp beside MuJoCo) are all this bpy has: the QP solves here.
    s = scene.tabletennis
    s.player_0.kind = "humanoid"
    s.player_0.controller = "WBC"
    s.recording_path = str(tmp_path / "wbc.npz")
    s.points, s.seed, s.bake_after_simulate = 1, 11, False
    assert bpy.ops.tabletennis.simulate() == {"FINISHED"}, s.status
    rec = load(tmp_path / "wbc.npz")
    assert rec.meta["settings"]["players"][0]["controller"] == "wbc"
    hits = [e for e in rec.events if e["kind"] == "hit"]
    assert hits and hits[0]["player"] == 0  # the humanoid served: its paddle struck the tossed ball


def _user_marker_and_objects(scene) -> tuple[set, list]:
    return {o.name for o in scene.objects}, [(m.name, m.frame) for m in scene.timeline_markers]


def test_bake_choices_frame_rate_and_an_invalid_range(scene, rally_recording: Path) -> None:
    rec = load(rally_recording)
    s = scene.tabletennis
    s.recording_path = str(rally_recording)
    assert bpy.ops.tabletennis.bake() == {"FINISHED"}  # everything, at the scene's 24 fps
    ball = scene.objects["TT Ball"]
    first_action = baked_action(ball)
    s.frame_rate, s.bake_ball, s.bake_markers, s.bake_score = "30", False, False, False
    markers = [(m.name, m.frame) for m in scene.timeline_markers]
    scores = sorted(o.name for o in scene.objects if o.type == "FONT")
    assert bpy.ops.tabletennis.bake() == {"FINISHED"}, s.status
    assert (scene.render.fps, scene.render.fps_base) == (30, 1.0)
    duration = rec.time[-1] - rec.time[0]
    assert (scene.frame_start, scene.frame_end) == (1, 1 + int(np.ceil(duration * 30 - 1e-9)))
    # The ball, markers and score keep the earlier bake; the paddles follow the new frame rate.
    assert baked_action(ball) == first_action and first_action.name in bpy.data.actions
    assert [(m.name, m.frame) for m in scene.timeline_markers] == markers
    assert sorted(o.name for o in scene.objects if o.type == "FONT") == scores
    paddle = scene.objects["TT Paddle 0"]
    assert baked_action(paddle) != first_action
    k = rec.n_frames // 2
    frame = 1 + (rec.time[k] - rec.time[0]) * 30
    scene.frame_set(int(frame), subframe=frame - int(frame))
    assert np.abs(np.array(paddle.matrix_world.translation) - rec.paddle_pos[0, k]).max() < 1e-4
    # A start frame that pushes the end past Blender's last frame: reported, nothing changes.
    before = _user_marker_and_objects(scene), (scene.frame_start, scene.frame_end)
    s.frame_start = 1048570
    with pytest.raises(RuntimeError, match="outside Blender's frames 0-1048574"):
        bpy.ops.tabletennis.bake()
    assert (_user_marker_and_objects(scene), (scene.frame_start, scene.frame_end)) == before
    assert "outside Blender's frames" in s.status


def _lagged(time_s, x, gain=0.6, half=2.74 / 2, lag_s=0.6) -> np.ndarray:
    """The rally camera's x by hand: gain x clamped to the table, a first-order lag of lag_s."""
    out, y = [], None
    for k in range(len(x)):
        goal = min(max(gain * x[k], -half), half)
        y = goal if y is None else y + (1 - np.exp(-(time_s[k] - time_s[k - 1]) / lag_s)) * (goal - y)
        out.append(y)
    return np.array(out)


def test_rally_camera_follows_the_ball_with_damping(scene, rally_recording: Path) -> None:
    rec = load(rally_recording)
    s = scene.tabletennis
    s.camera_rig, s.recording_path = "RALLY", str(tmp := rally_recording)
    assert tmp.exists()
    scene.render.fps = 30
    assert bpy.ops.tabletennis.bake() == {"FINISHED"}
    assert bpy.ops.tabletennis.add_camera() == {"FINISHED"}
    cam = scene.camera
    assert cam.name == "TT Rally Camera"
    expected = _lagged(rec.time, rec.ball_pos[:, 0])
    cam_x = []
    for frame in range(scene.frame_start, scene.frame_end, 7):
        scene.frame_set(frame)
        t = rec.time[0] + (frame - 1) / 30
        want = np.interp(t, rec.time, expected)
        assert abs(cam.matrix_world.translation.x - want) < 1e-4, frame
        target = cam.constraints[0].target
        assert abs(target.matrix_world.translation.x - want) < 1e-4
        view = -np.array(cam.matrix_world)[:3, 2]
        to_target = np.array(target.matrix_world.translation - cam.matrix_world.translation)
        assert np.dot(view, to_target / np.linalg.norm(to_target)) > 0.999
        cam_x.append(cam.matrix_world.translation.x)
    assert np.ptp(cam_x) > 0.2  # it moves with the rally
    # Keys in one Action of its own, one key per frame; a re-bake re-keys it without leaving old ones.
    # (Before Blender 4.4, without slotted Actions: an Action each for the camera and its target.)
    if bpy.app.version >= (4, 4, 0):
        assert len(cam.animation_data.action.slots) == 2
    n_actions = 1 if bpy.app.version >= (4, 4, 0) else 2
    assert all(o.animation_data.action.get("tts_camera") for o in (cam, target))
    assert bpy.ops.tabletennis.bake() == {"FINISHED"}
    assert sum(a.get("tts_camera", False) for a in bpy.data.actions) == n_actions


def test_rally_camera_needs_a_recording(scene, tmp_path: Path) -> None:
    s = scene.tabletennis
    s.camera_rig, s.recording_path = "RALLY", str(tmp_path / "none.npz")
    with pytest.raises(RuntimeError, match="follows a recording"):
        bpy.ops.tabletennis.add_camera()


def test_match_presets_ship_save_load_and_report_broken_ones(scene, installed: Path, tmp_path: Path) -> None:
    menu = "TABLETENNIS_MT_match_presets"
    paths = bpy.utils.preset_paths("tabletennis/match")
    shipped = installed / "presets" / "tabletennis" / "match"
    assert str(shipped) in paths
    s = scene.tabletennis
    assert bpy.ops.script.execute_preset(
        filepath=str(shipped / "Humanoid_vs_paddle.py"), menu_idname=menu
    ) == {"FINISHED"}
    assert (s.mode, s.points, s.first_server, s.player_0.kind, s.player_0.height_m) == (
        "match",
        3,
        1,
        "humanoid",
        pytest.approx(1.8),
    )
    assert bpy.ops.script.execute_preset(filepath=str(shipped / "Attacking_match.py"), menu_idname=menu) == {
        "FINISHED"
    }
    p0 = s.player_0
    assert (p0.strategy, p0.limits, s.player_1.strategy) == ("competitive", True, "human-like")
    assert (p0.aggressiveness, p0.target_spread) == (pytest.approx(0.6), pytest.approx(1.2))
    s.mode, s.points, s.seed, s.player_1.speed_noise = "rally", 7, 42, 0.25
    assert bpy.ops.tabletennis.match_preset_add(name="My drill") == {"FINISHED"}
    (saved,) = [
        Path(p) / "My_drill.py"
        for p in bpy.utils.preset_paths("tabletennis/match")
        if (Path(p) / "My_drill.py").exists()
    ]
    assert not saved.is_relative_to(installed)  # the user's own presets live in the user folder
    s.mode, s.points, s.seed, s.player_1.speed_noise = "match", 1, 0, 0.0
    bpy.ops.script.execute_preset(filepath=str(saved), menu_idname=menu)
    assert (s.mode, s.points, s.seed, s.player_1.speed_noise) == ("rally", 7, 42, pytest.approx(0.25))
    broken = saved.with_name("Broken.py")
    broken.write_text("import bpy\nsettings = bpy.context.scene.tabletennis\nsettings.points = 'many'\n")
    with pytest.raises(RuntimeError, match="Failed to execute the preset"):
        bpy.ops.script.execute_preset(filepath=str(broken), menu_idname=menu)
    with pytest.raises(RuntimeError, match="Failed to execute the preset"):
        bpy.ops.script.execute_preset(filepath=str(tmp_path / "gone.py"), menu_idname=menu)
    assert s.points == 7
    broken.unlink()
    saved.unlink()


def test_serve_settings_reach_the_simulation(scene, tmp_path: Path) -> None:
    import numpy as np

    from tests.addon.helpers import load, simulate_file

    s = scene.tabletennis
    s.serve_target, s.serve_depth_m, s.serve_y_m, s.toss_height_m = "FIXED", 0.9, 0.3, 0.5
    rec = load(simulate_file(scene, tmp_path / "serve.npz", points=2, seed=3))
    settings = rec.meta["settings"]
    assert (settings["serve_depth_m"], settings["serve_y_m"], settings["toss_height_m"]) == (0.9, 0.3, 0.5)
    events = rec.events
    for i, e in enumerate(events):
        if e["kind"] != "serve":
            continue
        bounces = [b for b in events[i:] if b["kind"] == "bounce"][:2]
        want = (0.9, -0.3) if e["player"] == 0 else (-0.9, 0.3)  # the receiver's view
        assert np.hypot(bounces[1]["pos"][0] - want[0], bounces[1]["pos"][1] - want[1]) < 0.3
