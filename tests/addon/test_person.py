"""Person (object): a keyed or constrained Blender object drives a simulated paddle that strikes the ball.

The checks are against the object itself (its world matrix at the frame each recording sample maps to)
and against physics (a choreographed swing through the agent's serve returns it to the swing's target).
"""

from __future__ import annotations

import importlib
import math
from pathlib import Path

import bpy
import numpy as np
import pytest
from mathutils import Matrix

from tests.addon.helpers import load, simulate_file

RATE_HZ = 120.0


def _backend(name: str):
    return importlib.import_module(f"sim_backend.{name}")


def _scene_at(scene, fps: int, frames: int) -> None:
    scene.render.fps, scene.render.fps_base = fps, 1.0
    scene.frame_start, scene.frame_end = 1, 1 + frames
    scene.tabletennis.frame_start = 1
    scene.tabletennis.rate_hz = RATE_HZ


def _keyed_empty(name: str, frames: list[int], positions, quats, interpolation: str = "BEZIER"):
    obj = bpy.data.objects.new(name, None)
    bpy.context.scene.collection.objects.link(obj)
    obj.rotation_mode = "QUATERNION"
    for frame, p, q in zip(frames, positions, quats, strict=True):
        obj.location = p
        obj.rotation_quaternion = q
        obj.keyframe_insert("location", frame=frame)
        obj.keyframe_insert("rotation_quaternion", frame=frame)
    for fcurve in _fcurves(obj):
        for key in fcurve.keyframe_points:
            key.interpolation = interpolation
    return obj


def _fcurves(obj) -> list:
    """The F-curves of `obj`'s Action (Blender 4.2's legacy list, or its slot's channel bag from 5.0)."""
    action, anim = obj.animation_data.action, obj.animation_data
    if hasattr(action, "fcurves"):
        return list(action.fcurves)
    from bpy_extras import anim_utils

    return list(anim_utils.action_get_channelbag_for_slot(action, anim.action_slot).fcurves)


def _world_poses(scene, obj, times, fps: float, frame_start: int):
    """The object's world position and rotation at each time's frame (read here, not by the add-on)."""
    out_p, out_q = [], []
    for t in times:
        frame = frame_start + t * fps
        scene.frame_set(int(frame // 1), subframe=frame - int(frame // 1))
        loc, rot, _ = obj.matrix_world.decompose()
        out_p.append(tuple(loc))
        out_q.append((rot.w, rot.x, rot.y, rot.z))
    return np.asarray(out_p), np.asarray(out_q)


def test_a_keyed_and_a_constrained_object_drive_the_paddle_frame_by_frame(scene, tmp_path: Path) -> None:
    _scene_at(scene, 24, 24 * 2)  # the scene ends at 2 s; the keys and the point go on past it
    face = (math.cos(-math.pi / 4), 0.0, math.sin(-math.pi / 4), 0.0)  # forehand face toward the table (-x)
    turned = (0.6532815, -0.2705981, 0.6532815, 0.2705981)  # the same, turned 45 degrees about z
    keyed = _keyed_empty(
        "My paddle", [1, 25, 49, 73], [(1.8, -0.4, 1.0), (1.6, 0.5, 1.2), (1.9, 0.0, 0.9), (1.7, -0.3, 1.1)],
        [face, turned, face, turned],
    )  # fmt: skip
    # A hand carried by the keyed object through a constraint (no keys of its own), 10 cm along its local +z.
    hand = bpy.data.objects.new("Hand", None)
    scene.collection.objects.link(hand)
    hand.location = (0.0, 0.0, 0.1)
    child_of = hand.constraints.new("CHILD_OF")
    child_of.target = keyed
    child_of.set_inverse_pending = False  # a plain child: world = keyed's world @ the hand's own
    child_of.inverse_matrix = Matrix.Identity(4)
    for obj in (keyed, hand):
        s = scene.tabletennis
        s.player_1.kind = "person"
        s.player_1.person_object = obj
        scene.frame_set(7)
        path = simulate_file(scene, tmp_path / f"{obj.name}.npz", mode="match", points=1, seed=1)
        assert scene.frame_current == 7  # sampling put the frame back
        rec = load(path)
        assert rec.meta["players"][1]["kind"] == "person"
        assert (tmp_path / f"{obj.name}.person1.csv").is_file()
        pos, quat = _world_poses(scene, obj, rec.time, 24.0, 1)
        err = np.linalg.norm(rec.paddle_pos[1] - pos, axis=1)
        angle = 2 * np.degrees(np.arccos(np.clip(np.abs(np.sum(rec.paddle_quat[1] * quat, axis=1)), 0, 1)))
        inside = rec.time <= 2.0
        assert rec.time[-1] > 2.5
        assert np.median(err[inside]) <= 0.01 and np.percentile(err[inside], 95) <= 0.01, err.max()
        assert np.percentile(angle[inside], 95) <= 1.0
        if obj is hand:  # the constraint's offset: 10 cm along the keyed object's face normal
            keyed_pos, keyed_quat = _world_poses(scene, keyed, rec.time[:50], 24.0, 1)
            w, x, y, z = keyed_quat.T
            normal = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)
            assert np.allclose(pos[:50], keyed_pos + 0.1 * normal, atol=1e-4)
        # After the scene's end the paddle holds the object's pose at the end frame.
        held = _world_poses(scene, obj, [2.0], 24.0, 1)[0][0]
        assert np.allclose(rec.paddle_pos[1, ~inside], held, atol=1e-4)


def test_a_choreographed_swing_returns_the_serve(scene, tmp_path: Path) -> None:
    """The object holds still while the agent serves; then it is keyed (each frame, linear) along the
    analytic planner's stroke at that serve, and the same seed's serve is returned to the stroke's target."""
    planner_mod, floating = _backend("ballistics.planner"), _backend("players.floating")
    flight = _backend("ballistics.flight")
    _scene_at(scene, 120, 120 * 4)
    s = scene.tabletennis
    s.serve_target, s.serve_depth_m, s.serve_y_m = "FIXED", 0.9, 0.2
    s.player_0.normal_noise_rad, s.player_0.speed_noise = 0.0, 0.0
    ready = floating.FloatingPaddlePlayer(1, planner_mod.RacketPlanner())
    paddle = _keyed_empty("Choreography", [1, 2], [ready.ready_pos] * 2, [ready.ready_quat] * 2)
    s.player_1.kind, s.player_1.person_object = "person", paddle
    settings = dict(mode="rally", points=1, seed=3)
    still = load(simulate_file(scene, tmp_path / "still.npz", **settings))
    bounce = next(e for e in still.events if e["kind"] == "bounce" and e["side"] == 0)
    i = int(np.searchsorted(still.time, bounce["t"])) + 1
    ball = flight.BallState(float(still.time[i]), tuple(still.ball_pos[i]), tuple(still.ball_vel[i]),
                            tuple(still.ball_spin[i]))  # fmt: skip
    planner = planner_mod.RacketPlanner()
    target = (-0.9, -0.3)
    plan = planner.plan_return(planner.hit_point(ball, 1), target)
    swing = floating.FloatingPaddlePlayer(1, planner)
    swing.follow(plan, ball.t_s, forehand=True)
    frames = list(range(1, 1 + int((plan.t_hit_s + 0.5) * 120)))
    commands = [swing.command((f - 1) / 120.0) for f in frames]
    bpy.data.objects.remove(paddle)
    paddle = _keyed_empty(
        "Choreography", frames, [c.pos for c in commands], [c.quat for c in commands], "LINEAR"
    )
    s.player_1.person_object = paddle
    rec = load(simulate_file(scene, tmp_path / "swing.npz", **settings))
    hits = [e for e in rec.events if e["kind"] == "hit" and e["player"] == 1]
    assert len(hits) == 1 and hits[0]["t"] == pytest.approx(plan.t_hit_s, abs=0.01)
    assert np.linalg.norm(np.subtract(hits[0]["vel_out"], hits[0]["vel_in"])) > 3.0
    landing = next(e for e in rec.events if e["kind"] == "bounce" and e["t"] > hits[0]["t"])
    assert landing["side"] == 0 and math.dist(landing["pos"][:2], target) < 0.1
    assert any(e["kind"] == "point" for e in rec.events)


def test_a_person_without_an_object_or_outside_the_arena_is_refused(scene, tmp_path: Path) -> None:
    _scene_at(scene, 24, 48)
    s = scene.tabletennis
    s.recording_path = str(tmp_path / "refused.npz")
    s.player_1.kind = "person"
    with pytest.raises(RuntimeError, match="player 1: a Person"):
        bpy.ops.tabletennis.simulate()
    assert "player 1: a Person (object) needs the object" in s.status
    far = _keyed_empty("Far", [1, 25], [(1.8, 0.0, 1.0), (1.8, 0.0, 4.0)], [(1, 0, 0, 0)] * 2, "LINEAR")
    s.player_1.person_object = far
    with pytest.raises(RuntimeError, match="outside the arena"):
        bpy.ops.tabletennis.simulate()
    assert "player 1 ('Far')" in s.status and "outside the arena" in s.status, s.status
    # z passes 3 m two thirds of the way from frame 1 to 25 (1 + 16 = frame 17): the first sample after it.
    frame = float(s.status.rsplit("(frame ", 1)[1].rstrip(")"))
    assert 17.0 - 1e-6 <= frame <= 17.0 + 24.0 / RATE_HZ + 1e-6
    assert not (tmp_path / "refused.npz").exists()
