"""The whole-body controller keeps its promises: no external wrench on the body, contact forces in their
friction pyramids, torques within the motors' limits; it stands and plays a push to the clip's paddle;
steps land where planned; a QP without a solution holds the body and says so instead of raising."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from sim_backend.skill.motion_clip import load_clip
from sim_backend.wbc.balance import BalancePlan
from sim_backend.wbc.body import BodyController, Command
from sim_backend.wbc.clip_play import play_clip
from sim_backend.wbc.footsteps import FootStep, StepTiming, plan_steps, steps_needed
from sim_backend.wbc.qp import convex_hull, polygon_halfplanes, pyramid
from sim_backend.wbc.track import ClipTrack, rotation_vector
from sim_backend.world.body_world import READY_KEY, build_body_world
from sim_backend.world.humanoid import PlayerConfig, joint_gains

MOTIONS = Path(__file__).resolve().parents[2] / "presets" / "motions"
MU = 0.8


def _standing():
    """One player on motors in the ready keyframe, its controller and the ready clip's track."""
    world = build_body_world([PlayerConfig()], motors=[True])
    m, p = world.model, world.players[0]
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(READY_KEY).id)
    return m, p, d, BodyController(m, p), ClipTrack(load_clip(MOTIONS / "ready.npz"), PlayerConfig())


def test_pyramid_edges_and_support_polygon_by_hand() -> None:
    e = pyramid(MU)
    # Every edge has unit normal part and tangential part mu along one axis: |f_t| <= mu f_n for any mix.
    assert np.allclose(e[2], 1.0) and np.allclose(np.abs(e[0]) + np.abs(e[1]), MU)
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], float)
    hull = convex_hull(square)
    assert len(hull) == 4  # the inner point is not on the hull
    normals, offsets = polygon_halfplanes(hull, 0.1)
    inside, outside = np.array([0.5, 0.5]), np.array([0.95, 0.5])  # 0.05 from an edge: outside the margin
    assert np.all(normals @ inside <= offsets) and not np.all(normals @ outside <= offsets)


def test_standing_balances_a_35_newton_push_with_zero_external_wrench() -> None:
    # The ready stance under ASE's PD gains topples at a 35 N push (../shared/FACTS.md); this one stands.
    m, p, d, body, ready = _standing()
    limits = np.array([g.force_limit_nm for g in joint_gains(p.config)])
    edges = pyramid(body.qp.cfg.friction)
    for _ in range(int(2.0 / m.opt.timestep)):
        t = float(d.time)
        log = body.step(t, d, Command(ready.sample(0.0)))
        sol = log.solution
        assert log.status == "ok"
        # Floating-base rows: M qacc + h = Jc^T f exactly, with f the feet's forces only.
        assert np.max(np.abs(sol.root_residual)) < 1e-6
        assert np.all(sol.beta >= -1e-9)
        f = sol.forces
        assert np.allclose(f, (np.kron(np.eye(8), edges) @ sol.beta).reshape(8, 3))  # pyramid edges only
        assert np.all(np.hypot(f[:, 0], f[:, 1]) <= MU * f[:, 2] + 1e-6)
        assert np.all(np.abs(d.ctrl[p.actuator_ids]) <= limits + 1e-9)
        d.xfrc_applied[body.qp.pelvis] = [35.0, 0, 0, 0, 0, 0] if 0.5 <= t < 0.6 else 0.0
        mujoco.mj_step(m, d)
    assert d.qpos[p.root_qpos.start + 2] > 0.85  # still standing


@pytest.mark.parametrize("name", ["forehand_push_00", "backhand_push_00", "backhand_drive_00"])
def test_clips_are_played_to_the_clips_paddle_at_the_contact_step(name: str) -> None:
    # The pushes from 10 cm further back than authored: there their thighs are 2-7 cm inside the table.
    shift = (-0.1, 0.0, 0.0) if "push" in name else (0.0, 0.0, 0.0)
    result = play_clip(load_clip(MOTIONS / f"{name}.npz"), shift=shift)
    assert not result.fell and result.foot_slide_m < 0.02
    assert result.max_root_residual < 1e-6 and result.max_cone_violation_n < 1e-4
    # Targets of the "Humanoids that rally" issue: pushes 0.5 cm / 1 deg, drives 1.5 cm / 2.5 deg / 0.25 m/s.
    if "push" in name:
        assert result.paddle_error_m < 0.005 and result.face_error_deg < 1.0
    else:
        assert (
            result.paddle_error_m < 0.015 and result.face_error_deg < 2.5 and result.velocity_error_mps < 0.25
        )


def test_steps_go_lead_foot_first_and_end_before_they_are_needed() -> None:
    feet = np.array([[-1.68, -0.157, 0.03], [-1.68, 0.157, 0.03]])  # right, left
    right = feet + [0.0, -0.3, 0.0]
    assert steps_needed(feet, right) == [0, 1]  # a move to the right: the right foot first
    assert steps_needed(feet, feet + [0.0, 0.3, 0.0]) == [1, 0]
    timing = StepTiming()
    steps = plan_steps(feet, right, t_done_s=2.0, t_now_s=0.0, timing=timing)
    assert steps[-1].t_land_s == pytest.approx(2.0 - timing.settle_s)
    assert steps[1].t_lift_s == pytest.approx(steps[0].t_land_s + timing.shift_s)
    assert plan_steps(feet, right, t_done_s=0.5, t_now_s=0.0, timing=timing) is None  # no time for two steps
    s = steps[0]
    start, mid, end = (s.sample(t)[0] for t in (s.t_lift_s, 0.5 * (s.t_lift_s + s.t_land_s), s.t_land_s))
    assert np.allclose(start, feet[0]) and np.allclose(end, right[0])
    assert mid[2] == pytest.approx(feet[0, 2] + timing.lift_m)  # the bump's top halfway
    assert np.allclose(s.sample(s.t_lift_s)[1], 0.0) and np.allclose(s.sample(s.t_land_s)[1], 0.0)


def test_the_balance_plan_is_a_pendulum_at_rest_over_its_last_support() -> None:
    feet = np.array([[0.0, -0.15, 0.0], [0.0, 0.15, 0.0]])
    step = FootStep(0, 0.2, 0.5, feet[0], feet[0] + [0.0, -0.3, 0.0], 0.05)
    plan = BalancePlan(0.0, feet, [step], com_height_m=0.9, shift_s=0.1)
    p_ref, xi_ref = plan.reference(0.35)
    assert np.allclose(p_ref, feet[1, 0:2])  # on the stance (left) foot during the swing
    p_end, xi_end = plan.reference(10.0)
    assert np.allclose(p_end, [0.0, -0.15]) and np.allclose(xi_end, p_end)  # at rest between the new feet
    # The divergent component obeys xi' = omega (xi - p) on the grid.
    k = 30
    dxi = (plan.xi[k + 1] - plan.xi[k]) / plan.dt
    assert np.allclose(dxi, plan.omega * (plan.xi[k] - plan.p[k]), atol=0.05)
    # A step with its own weight shift (a shuffle's later steps): the pressure reaches the stance foot over it.
    quick = FootStep(0, 0.2, 0.5, feet[0], feet[0] + [0.0, -0.3, 0.0], 0.05, shift_s=0.04)
    plan = BalancePlan(0.0, feet, [quick], com_height_m=0.9, shift_s=0.1)
    assert np.allclose(plan.reference(0.15)[0], [0.0, 0.0])  # before its shift: between the soles
    # 0.015 s into its 0.04 s shift: 0.375 of the way onto the left sole.
    assert np.allclose(plan.reference(0.175)[0], 0.375 * feet[1, 0:2])


def test_a_step_without_a_solution_holds_the_body_and_logs_it(monkeypatch) -> None:
    m, p, d, body, ready = _standing()
    # The solver finds nothing, with or without the limits (as daqp says of an infeasible problem).
    monkeypatch.setattr(body.qp, "_qp", lambda *args: (None, "daqp exit flag -1"))
    log = body.step(0.0, d, Command(ready.sample(0.0)))
    assert log.status.startswith("no solution") and body.failures == 1
    limits = np.array([g.force_limit_nm for g in joint_gains(p.config)])
    assert np.all(np.isfinite(d.ctrl)) and np.all(np.abs(d.ctrl[p.actuator_ids]) <= limits)


def test_a_step_whose_planted_feet_cannot_be_held_still_keeps_the_torque_limits(monkeypatch) -> None:
    # daqp finds nothing while the planted feet's no-acceleration rows are hard constraints (as after a
    # fast stroke, when holding them needs more torque than the motors have): the QP keeps the floating
    # base's equations and the torque limits and makes those rows a heavy cost, instead of clipping.
    m, p, d, body, ready = _standing()
    solve = body.qp._qp

    def without_feet(hess, grad, a_eq, b_eq, blocks, lo, hi):
        return (None, "daqp exit flag -1") if len(b_eq) > 6 else solve(hess, grad, a_eq, b_eq, blocks, lo, hi)

    monkeypatch.setattr(body.qp, "_qp", without_feet)
    log = body.step(0.0, d, Command(ready.sample(0.0)))
    assert log.status == "feet soft"
    sol = log.solution
    assert np.max(np.abs(sol.root_residual)) < 1e-6  # still no external wrench
    assert np.all(np.abs(sol.tau) <= body.qp.limits + 1e-9)
    f = sol.forces
    assert np.all(np.hypot(f[:, 0], f[:, 1]) <= MU * f[:, 2] + 1e-6)
    assert np.all(f.reshape(2, 4, 3)[:, :, 2].sum(axis=1) >= body.qp.cfg.min_foot_force_n - 1e-6)
    # The feet barely move in the plan: their rows weigh 1e4 against the tasks.
    foot = body.qp.foot_geoms[0]
    j, jdq = body.qp.jacobians(d, d.geom_xpos[foot], body.qp.foot_bodies[0], dot=True)
    assert np.linalg.norm(j @ sol.qacc + jdq) < 1.0  # m/s^2 (and rad/s^2)


def test_rotation_vector_recovers_axis_and_angle_of_rodrigues_rotations() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(0.0, np.pi - 1e-3)
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        r = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)  # Rodrigues, written out here
        assert np.allclose(rotation_vector(r), axis * angle, atol=1e-9)
    assert np.allclose(rotation_vector(np.eye(3)), 0.0)
    half_turn = np.diag([1.0, -1.0, -1.0])  # pi about x: the axis from the symmetric part
    assert np.allclose(np.abs(rotation_vector(half_turn)), [np.pi, 0.0, 0.0])


def test_the_com_height_row_is_light_unless_the_body_leaves_its_plans_height() -> None:
    """The CoM task's height row at `height_scale` of the others while the CoM is within `band_m` of its
    plan's height, ramped to full between `band_m` and 2 x `band_m` off it, above or below; the horizontal
    rows never change."""
    from sim_backend.wbc import tasks as T

    m, p, d, body, _ = _standing()
    mujoco.mj_forward(m, d)
    qp = body.qp
    qp.begin(d)
    c, _ = qp.com(d)
    gains, zero = T.Gains(100.0, 20.0), np.zeros(3)
    cases = ((0.0, 0.1), (0.02, 0.1), (-0.02, 0.1), (0.03, 0.1 + 0.9 * 0.5), (-0.03, 0.55), (0.05, 1.0),
             (-0.2, 1.0))  # fmt: skip
    for up, k in cases:
        plan = c + [0.01, -0.02, up]  # the plan's height `up` m above the CoM
        full = T.com_task(qp, d, plan, zero, zero, 100.0, gains)
        light = T.com_task(qp, d, plan, zero, zero, 100.0, gains, height_scale=0.1, band_m=0.02)
        assert np.allclose(light.a[0:2], full.a[0:2]) and np.allclose(light.b[0:2], full.b[0:2])
        assert np.allclose(light.a[2], k * full.a[2]) and np.isclose(light.b[2], k * full.b[2])
    # The full row itself: total vertical force = m (g + kp dz - kd vz), kp = 100, kd = 20.
    full = T.com_task(qp, d, c + [0.0, 0.0, 0.06], zero, zero, 100.0, gains)
    v = qp.com(d)[1]
    assert np.isclose(full.b[2], qp.mass * (9.81 + 100.0 * 0.06 - 20.0 * v[2]), rtol=1e-3)


def test_the_capture_point_bounds_the_coms_push_in_double_support_unless_the_command_lifts_it() -> None:
    """The QP's capture point, c + v T + a T^2/2 + (v + a T)/omega with T = 0.3 s and omega = sqrt(g / h),
    stays 1 cm inside the soles' polygon: a forward CoM acceleration of 3 m/s^2 asked of the ready stance
    would carry it out, so the body gets only what keeps it in; without the constraint it gets the 3 m/s^2."""
    got = {}
    for capture in (True, False):
        m, p, d, body, ready = _standing()
        mujoco.mj_forward(m, d)
        body.qp.begin(d)
        c, v = body.qp.com(d)
        log = body.step(
            0.0, d, Command(ready.sample(0.0), com=(c, v, np.array([3.0, 0.0, 0.0])), capture=capture)
        )
        assert log.status == "ok"
        mass = float(m.body_subtreemass[body.qp.pelvis])
        got[capture] = log.solution.forces.sum(axis=0)[0:2] / mass  # the CoM's horizontal acceleration
        corners = log.solution.corners
    cfg = body.qp.cfg
    t = cfg.capture_horizon_s
    omega = np.sqrt(9.81 / (c[2] - corners[:, 2].min()))
    normals, offsets = polygon_halfplanes(convex_hull(corners[:, 0:2]), cfg.capture_margin_m)

    def capture_point(a):
        return c[0:2] + v[0:2] * t + a * t * t / 2 + (v[0:2] + a * t) / omega

    assert np.max(normals @ capture_point(np.array([3.0, 0.0])) - offsets) > 0.05  # asked: well outside
    assert np.max(normals @ capture_point(got[True]) - offsets) < 1e-6  # got: inside
    assert got[True][0] < 1.5
    assert np.allclose(got[False], [3.0, 0.0], atol=0.05)  # no capture point: the CoM task's own


def test_the_paddle_task_can_leave_the_blades_spin_in_its_own_plane_free() -> None:
    """A paddle goal that differs from the paddle only by a turn about the face normal (which the ball does not
    feel): with the spin row at full weight the task asks kp x that turn of angular acceleration about the
    normal; at spin scale 0 it asks nothing, and a turn about an axis in the face plane is asked in full."""
    from sim_backend.wbc import tasks as T
    from sim_backend.wbc.aim import axis_turn

    m, p, d, ctl, _ = _standing()
    d.qvel[:] = 0.0  # at rest: no velocity or Jdot qd terms
    mujoco.mj_forward(m, d)
    ctl.qp.begin(d)
    site = p.paddle_site_id
    pos, rot = d.site_xpos[site].copy(), d.site_xmat[site].reshape(3, 3).copy()
    n, inplane = rot[:, 2], rot[:, 0]
    gains = T.Gains(900.0, 60.0)
    zero = np.zeros(3)
    for axis, free in ((n, True), (inplane, False)):
        goal = T.PaddleGoal(pos, axis_turn(axis, 0.3) @ rot, zero, zero, zero, zero)
        full = T.paddle_task(ctl.qp, d, goal, 100.0, gains)
        spin_free = T.paddle_task(ctl.qp, d, goal, 100.0, gains, spin_scale=0.0)
        assert np.allclose(full.b[3:6], 900.0 * 0.3 * axis, atol=1e-6)
        assert np.allclose(spin_free.b[3:6], 0.0 if free else 900.0 * 0.3 * axis, atol=1e-6)
        assert np.allclose(spin_free.b[0:3], full.b[0:3]) and np.allclose(spin_free.a[0:3], full.a[0:3])
        # The Jacobian's angular rows lose their component along the goal's face normal and keep the rest.
        g_n = goal.rot[:, 2]
        assert np.allclose(g_n @ spin_free.a[3:6], 0.0, atol=1e-12)
        assert np.allclose(goal.rot[:, 0] @ spin_free.a[3:6], goal.rot[:, 0] @ full.a[3:6])
