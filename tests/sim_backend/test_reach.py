"""The reach correction and the face-for-swing solver, against hand computations."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim_backend.ball_world import BallPhysics
from sim_backend.body_world import build_body_world
from sim_backend.dimensions import GRAVITY_MPS2
from sim_backend.flight import CONTACT_Z_M, BallState
from sim_backend.humanoid import PlayerConfig, joint_names, joint_ranges_rad, ready_pose, ready_root_quat
from sim_backend.planner import RacketPlanner
from sim_backend.reach import Reach, ReachConfig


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
