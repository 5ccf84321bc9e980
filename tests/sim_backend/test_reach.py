"""The reach correction and the face-for-swing solver, against hand computations."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim_backend.ballistics.flight import CONTACT_Z_M, BallState
from sim_backend.ballistics.planner import RacketPlanner
from sim_backend.skill.reach import Reach, ReachConfig
from sim_backend.world.body_world import build_body_world
from sim_backend.world.dimensions import GRAVITY_MPS2
from sim_backend.world.humanoid import (
    PlayerConfig,
    joint_names,
    joint_ranges_rad,
    ready_pose,
    ready_root_quat,
)
from sim_backend.world.physics import BallPhysics


def _vacuum_landing(p, v):
    """Hand computation: where a ball from p with velocity v comes down to table contact height."""
    a, b, c = -0.5 * GRAVITY_MPS2, v[2], p[2] - CONTACT_Z_M
    t = (-b - math.sqrt(b * b - 4 * a * c)) / (2 * a)
    return p[0] + v[0] * t, p[1] + v[1] * t


def test_face_for_swing_recovers_the_mirror_law_normal_in_vacuum():
    # No drag, no spin, a frictionless racket: the impact is the mirror law
    # v_out = v_in - (1 + e) ((v_in - v_r) . n) n, and the flight a parabola.
    physics = BallPhysics(drag_coefficient=0.0, paddle_friction=0.0)
    e = physics.paddle_restitution
    p, v_in, v_r = np.array([-1.6, 0.1, 1.0]), np.array([-4.0, 0.3, 0.5]), np.array([0.5, 0.0, 0.2])
    n_true = np.array([0.95, -0.05, 0.3])
    n_true /= np.linalg.norm(n_true)
    v_out = v_in - (1 + e) * np.dot(v_in - v_r, n_true) * n_true
    target = _vacuum_landing(p, v_out)
    assert 0.0 < target[0] < 1.37 and abs(target[1]) < 0.76  # a legal return, so the test means something
    planner = RacketPlanner(physics)
    start = n_true + np.array([0.0, 0.1, -0.05])  # about 6 degrees off
    n, miss = planner.face_for_swing(
        BallState(0.0, tuple(p), tuple(v_in), (0.0, 0.0, 0.0)),
        tuple(v_r),
        target,
        tuple(start),
        iterations=10,
    )
    assert miss < 0.01
    assert np.degrees(np.arccos(min(1.0, float(np.dot(n, n_true))))) < 0.3


def _paddle(model, data, site, qpos):
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    return data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy()


@pytest.mark.parametrize("handedness", ["right", "left"])
def test_reach_bends_only_torso_and_playing_arm_to_put_the_paddle_on_the_goal(handedness):
    config = PlayerConfig(handedness)
    world = build_body_world([config])
    model, data, p = world.model, mujoco.MjData(world.model), world.players[0]
    site = p.paddle_site_id
    ref = np.concatenate([[0.0, 0.0, 0.9], ready_root_quat(0.0), ready_pose(config)])
    start, start_rot = _paddle(model, data, site, ref)
    goal = start + np.array([0.12, -0.06, 0.08])
    reach = Reach(config, ReachConfig(iterations=20))
    miss = 1.0
    for _ in range(5):  # a few control ticks, the body standing on its reference
        miss = reach.update(ref[0:7], ref, ref, goal)
    bent = ref.copy()
    bent[7:] = reach.applied(ref[7:], 1.0)
    got, got_rot = _paddle(model, data, site, bent)  # independent forward kinematics
    assert np.linalg.norm(got - goal) < 0.01 and miss < 0.01
    # The face keeps the reference's orientation within a few degrees.
    assert np.degrees(np.arccos(np.clip(np.dot(got_rot[:, 2], start_rot[:, 2]), -1, 1))) < 5.0
    names = joint_names(config)
    hand = handedness
    moved = {names[i] for i in np.nonzero(np.abs(reach.offset) > 1e-9)[0]}
    allowed = {
        n for n in names if n.startswith(("abdomen_", f"{hand}_shoulder", f"{hand}_elbow", f"{hand}_wrist"))
    }
    assert moved and moved <= allowed
    lo, hi = joint_ranges_rad(config).T
    assert np.all(bent[7:] >= lo - 1e-12) and np.all(bent[7:] <= hi + 1e-12)


def test_reach_carries_the_bodys_offset_from_its_reference_to_the_contact():
    # The body stands 0.1 m behind its reference: the arm must make up the 0.1 m.
    config = PlayerConfig()
    world = build_body_world([config])
    model, data, site = world.model, mujoco.MjData(world.model), world.players[0].paddle_site_id
    ref = np.concatenate([[0.0, 0.0, 0.9], ready_root_quat(0.0), ready_pose(config)])
    goal, _ = _paddle(model, data, site, ref)
    body = ref[0:7].copy()
    body[0] -= 0.1
    reach = Reach(config, ReachConfig(iterations=20))
    for _ in range(5):
        reach.update(body, ref, ref, goal)
    actual = ref.copy()
    actual[0:7] = body
    actual[7:] = reach.applied(ref[7:], 1.0)
    got, _ = _paddle(model, data, site, actual)
    assert np.linalg.norm(got - goal) < 0.01


def test_reach_weight_schedule():
    c = ReachConfig(fade_in_s=0.4, settle_s=0.1, hold_s=0.1, fade_out_s=0.2)
    reach = Reach(PlayerConfig(), c)
    tc = 2.0
    assert reach.weight(tc - 0.5, tc) == pytest.approx(0.0, abs=1e-12)  # before the fade-in
    assert reach.weight(tc - 0.3, tc) == pytest.approx(0.5)  # half-way: smoothstep(0.5) = 0.5
    assert reach.weight(tc - 0.1, tc) == 1.0 and reach.weight(tc + 0.1, tc) == 1.0
    assert reach.weight(tc + 0.2, tc) == pytest.approx(0.5)
    assert reach.weight(tc + 0.3, tc) == pytest.approx(0.0, abs=1e-12)


def _rotvec(r_from: np.ndarray, r_to: np.ndarray) -> np.ndarray:
    """Hand computation: the world rotation vector taking frame `r_from` to `r_to` (Rodrigues)."""
    r = r_to @ r_from.T
    angle = math.acos(np.clip((np.trace(r) - 1) / 2, -1.0, 1.0))
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / (2 * math.sin(angle))
    return angle * axis


@pytest.mark.parametrize("handedness", ["right", "left"])
def test_face_turn_turns_the_paddle_by_the_asked_rotation_with_the_wrist_alone(handedness):
    config = PlayerConfig(handedness)
    world = build_body_world([config])
    model, data, site = world.model, mujoco.MjData(world.model), world.players[0].paddle_site_id
    q = np.concatenate([[0.0, 0.0, 0.9], ready_root_quat(0.0), ready_pose(config)])
    reach = Reach(config)
    assert [joint_names(config)[i] for i in reach.wrist] == [f"{handedness}_wrist_{a}" for a in "xyz"]
    pos0, rot0 = _paddle(model, data, site, q)
    # A small turn (3 degrees) about an axis in the blade's plane.
    want = 0.05 * rot0[:, 0] / np.linalg.norm(rot0[:, 0])
    free = reach.face_turn(q, want, reach.wrist, damping=1e-4, hold_weight=0.0)
    turned = q.copy()
    turned[7 + reach.wrist] += free
    pos1, rot1 = _paddle(model, data, site, turned)  # independent forward kinematics
    np.testing.assert_allclose(_rotvec(rot0, rot1), want, atol=0.005)
    # Holding the paddle centre: it moves less, and the face still turns the asked way.
    held = q.copy()
    held[7 + reach.wrist] += reach.face_turn(q, want, reach.wrist)
    pos2, rot2 = _paddle(model, data, site, held)
    assert np.linalg.norm(pos2 - pos0) < np.linalg.norm(pos1 - pos0)
    assert np.dot(_rotvec(rot0, rot2), want) > 0.5 * np.dot(want, want)


def test_the_face_loop_turns_only_the_wrist_toward_the_face_for_the_measured_swing_and_lets_go():
    from sim_backend.players.humanoid import BodyGroup
    from sim_backend.skill.ball_control import ReachGoal, StrokeChoice
    from sim_backend.skill.controller import SkillController
    from sim_backend.skill.loaders import load_controller
    from sim_backend.skill.reference import StrokeLibrary

    lib = StrokeLibrary.load()
    group = BodyGroup([PlayerConfig()], [0])
    ctl = SkillController(load_controller(None), lib, BallPhysics(), 0, group.world.players[0], 0.0)
    ctl.reset(0.0, group.data)
    data, p = group.data, group.world.players[0]
    ctl.act(0.0, data, group.paddle(0))  # a tick: the ready stance's PD targets
    ctl.next_control_s = 10.0  # (the calls below fall between ticks)
    paddle = group.paddle(0)
    stroke = lib.strokes["forehand_push"][0]
    ball = BallState(0.5, tuple(np.asarray(paddle.pos) + [0.0, 0.0, 0.05]), (3.0, 0.0, -1.0), (0.0, 0.0, 0.0))
    tr = ctl.tracks[0]
    tr.choice = StrokeChoice("forehand_push", stroke, 0.5, ball, 0.0, np.zeros(3), None)
    tr.goal = ReachGoal.of(ball, (0.8, 0.0), (-0.6, 0.0, 0.8), stroke, 0.0)
    before = data.ctrl.copy()
    ctl.act(0.45, data, paddle)  # 0.05 s before the contact, between ticks
    changed = np.nonzero(np.abs(data.ctrl - before) > 1e-9)[0]
    assert set(changed) <= set(p.actuator_ids[ctl.wrist]) and len(changed) > 0
    # The new wrist targets turn the face toward the one the planner gives for the measured velocity.
    n, _ = ctl.planner.face_for_swing(
        ball, tuple(paddle.vel), (0.8, 0.0), tuple(tr.goal.normal), iterations=3
    )
    want = tr.goal.face_sign * np.asarray(n)
    model, mdata = ctl.tracks[0].reach.model, mujoco.MjData(ctl.tracks[0].reach.model)
    q = data.qpos[p.root_qpos.start : p.joint_qpos.stop].copy()
    site = ctl.tracks[0].reach.p.paddle_site_id
    _, rot0 = _paddle(model, mdata, site, q)
    q[7 + ctl.wrist] += (data.ctrl - before)[p.actuator_ids[ctl.wrist]] / ctl.face_loop.gain
    _, rot1 = _paddle(model, mdata, site, q)
    assert np.dot(rot1[:, 2], want) > np.dot(rot0[:, 2], want)
    # After the contact (past the release) the wrist targets are the tick's again; serves are left alone.
    ctl.act(0.56, data, paddle)
    np.testing.assert_array_equal(data.ctrl, before)
    ctl.serving = True
    ctl.act(0.45, data, paddle)
    np.testing.assert_array_equal(data.ctrl, before)
