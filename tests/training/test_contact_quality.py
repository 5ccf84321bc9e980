"""Where the drill's touched balls met the blade, and the face error at the contact (training.evaluation)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_backend.ballistics.flight import BallState, landing
from sim_backend.ballistics.planner import RacketPlanner
from sim_backend.ballistics.racket import hit
from sim_backend.players.floating import PaddleCommand
from sim_backend.world import quat
from sim_backend.world.dimensions import BALL, PADDLE
from sim_backend.world.physics import BallPhysics
from training.drill import StrokeRecord, ball_on_blade
from training.evaluation.metrics import contact_quality, lands_on_far_half, resolved_face


def test_the_ball_is_found_in_the_paddle_frame_where_the_paddle_has_moved_to_by_the_contact():
    # Paddle turned 90 degrees about z (its x along world y), moving 1 m/s along x for 10 ms.
    q = quat.from_axis_angle((0.0, 0.0, 1.0), math.pi / 2)
    paddle = PaddleCommand((1.0, 2.0, 1.0), q, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    rel = ball_on_blade((1.01, 2.03, 1.025), paddle, 0.01)
    np.testing.assert_allclose(rel, (0.03, 0.0, 0.025), atol=1e-12)
    # Spinning a quarter turn about z in those 10 ms: world y is the paddle's x at the contact.
    spin = PaddleCommand(
        (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, math.pi / 2 / 0.01)
    )
    np.testing.assert_allclose(ball_on_blade((0.0, 0.05, 0.0), spin, 0.01), (0.05, 0.0, 0.0), atol=1e-12)


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


# A ball coming at the player on side 0 (x < 0) and a racket face and swing that return it.
BALL_IN = BallState(0.0, (-1.6, 0.1, 0.95), (-5.0, 0.2, 0.8), (0.0, 30.0, 0.0))
NORMAL = _unit((1.0, 0.05, 0.1))
SWING = (2.0, 0.0, 0.5)


def _landing_of(normal):
    phys = BallPhysics()
    imp = hit(BALL_IN.vel, BALL_IN.spin, tuple(normal), SWING, phys.paddle_restitution, phys.paddle_friction)
    land, clearance = landing(BallState(0.0, BALL_IN.pos, imp.vel_out, imp.spin_out))
    return land, clearance


def _record(normal, blade_xy, target, good=False):
    rec = StrokeRecord("forehand_drive", target, True, hit=True, good=good)
    rec.contact_ball = BALL_IN
    rec.contact_normal = np.asarray(normal, float)
    rec.contact_racket_vel = np.asarray(SWING, float)
    rec.contact_blade = np.array([blade_xy[0], blade_xy[1], BALL.radius_m + PADDLE.blade_half_thickness_m])
    return rec


def test_the_scenario_returns_the_ball_to_the_far_half():
    land, clearance = _landing_of(NORMAL)
    assert land is not None and clearance > 0 and 0.0 < land.pos[0] < 1.37 and abs(land.pos[1]) < 0.76
    planner = RacketPlanner()
    assert lands_on_far_half(BALL_IN, NORMAL, SWING, planner)
    # Face turned down 60 degrees: into the own court or the net, not a return.
    down = _unit((1.0, 0.05, -1.5))
    assert not lands_on_far_half(BALL_IN, down, SWING, planner)


@pytest.mark.parametrize("tilt_deg", [4.0, 10.0])
def test_the_face_error_is_the_angle_to_the_face_that_lands_the_ball_on_its_target(tilt_deg):
    land, _ = _landing_of(NORMAL)
    target = (land.pos[0], land.pos[1])
    # The contact's face: the returning face turned by tilt_deg about an axis across it.
    axis = _unit(np.cross(NORMAL, (0.0, 0.0, 1.0)))
    tilted = np.asarray(quat.rotate(quat.from_axis_angle(tuple(axis), math.radians(tilt_deg)), tuple(NORMAL)))
    want = resolved_face(RacketPlanner(), BALL_IN, SWING, target, tilted)
    assert want is not None
    assert math.degrees(math.acos(np.clip(np.dot(want, NORMAL), -1, 1))) < 0.5
    q = contact_quality([_record(tilted, (0.0, 0.0), target)])
    assert q["face_error_median_deg"] == pytest.approx(tilt_deg, abs=0.5)
    assert q["good_if_face_resolved"] == 1 and q["face_unsolved"] == 0


def test_contacts_are_banded_by_where_the_ball_met_the_blade():
    land, _ = _landing_of(NORMAL)
    target = (land.pos[0], land.pos[1])
    r = PADDLE.blade_radius_m
    recs = [
        _record(NORMAL, (0.01, -0.02), target, good=True),  # 2.2 cm: centred
        _record(NORMAL, (0.05, 0.03), target, good=True),  # 5.8 cm: off-centre
        _record(NORMAL, (0.0, -0.9 * r), target),  # off-centre
        _record(NORMAL, (0.07, 0.04), target),  # 8.1 cm: beyond the 7.6 cm blade, the rim
    ]
    missed = StrokeRecord("forehand_push", target, True)  # never touched: not counted
    q = contact_quality(recs + [missed])
    assert q["contacts"] == 4
    assert (q["centred_contacts"], q["off_centre_contacts"], q["edge_contacts"]) == (1, 2, 1)
    assert (q["centred_good"], q["off_centre_good"], q["edge_good"]) == (1, 1, 0)
    # The face contacts' face is the returning one: no error, and every one returned by it.
    assert q["face_error_median_deg"] == pytest.approx(0.0, abs=0.5)
    assert q["good_if_face_resolved"] == 3
    radial = sorted([math.hypot(0.01, 0.02), math.hypot(0.05, 0.03), 0.9 * r, math.hypot(0.07, 0.04)])
    assert q["blade_offset_median_m"] == pytest.approx((radial[1] + radial[2]) / 2)


def test_the_drill_records_face_contacts_a_ball_radius_and_half_a_blade_off_the_blade_plane():
    from sim_backend.ballistics.launcher import LaunchSpec
    from sim_backend.skill.controller import SkillController
    from sim_backend.skill.loaders import load_controller
    from sim_backend.skill.reference import StrokeLibrary
    from sim_backend.world.humanoid import PlayerConfig
    from training.drill import run_drill

    policy, library = load_controller(None), StrokeLibrary.load()

    def make(group, physics):
        return SkillController(policy, library, physics, 0, group.world.players[0], 0.0)

    result = run_drill(PlayerConfig(), make, 12, LaunchSpec(), seed=1)
    face = [
        s
        for s in result.strokes
        if s.hit and math.hypot(*s.contact_blade[:2]) < PADDLE.blade_radius_m - BALL.radius_m
    ]
    assert face, "no contact on the blade's face in 12 balls"
    for s in face:
        face_z = np.asarray(quat.rotate(tuple(s.contact_paddle[1]), (0.0, 0.0, 1.0)))
        # The contact normal is the face's normal, on the side the ball is.
        assert abs(np.dot(s.contact_normal, face_z)) > 0.95
        assert np.sign(s.contact_blade[2]) == np.sign(np.dot(s.contact_normal, face_z))
        # The ball centre a ball radius plus half the blade off its plane, within one 0.83 ms substep of
        # the racket's approach (about 8 m/s: 7 mm).
        assert abs(abs(s.contact_blade[2]) - (BALL.radius_m + PADDLE.blade_half_thickness_m)) < 0.01
