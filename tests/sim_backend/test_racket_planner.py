"""Racket impact, its inverse, the planner and the ball launcher against hand formulas and the ball world.

Expected numbers come from formulas written out here (the mirror law of FACTS.md, the vacuum parabola,
the net Magnus force rho V (C_M - 1/2) (w x v) of docs/physics.md), from the Nakashima rebound of
tests/sim_backend/reference_ball.py (written apart from the simulator) applied in the racket's frame, or
from the ball world itself playing what the planner and the launcher predicted. Run with `-s` to see
the measured worst cases.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_backend.ballistics import racket
from sim_backend.ballistics.flight import BallState
from sim_backend.ballistics.launcher import HARD_LAUNCH, BallLauncher, LaunchSpec
from sim_backend.ballistics.planner import RacketPlanner, ballistic_velocity
from sim_backend.world.ball_world import BallWorld
from sim_backend.world.dimensions import BALL, PADDLE, TABLE
from sim_backend.world.physics import BallPhysics
from tests.sim_backend.reference_ball import nakashima_rebound

PHYS = BallPhysics()
E = PHYS.paddle_restitution
G = 9.81  # m/s^2 (FACTS.md)
R = BALL.radius_m
SURFACE_TABLE = 0
SURFACE_PADDLE0 = 3


def report(msg: str) -> None:
    print(f"\n[test_racket_planner] {msg}")


def random_unit(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def mirror_law(v_in: np.ndarray, v_r: np.ndarray, n: np.ndarray, e: float) -> np.ndarray:
    """FACTS.md: v_out = v_in,t + (v_r.n) n + e [(v_r.n) - (v_in.n)] n (rows of (k, 3) arrays)."""
    vin_n = np.sum(v_in * n, axis=1, keepdims=True)
    vr_n = np.sum(v_r * n, axis=1, keepdims=True)
    return (v_in - vin_n * n) + vr_n * n + e * (vr_n - vin_n) * n


def basis_with_z(n: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) whose rows are an orthonormal frame with third row the unit vector n."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    a = np.cross(n, helper)
    a /= np.linalg.norm(a)
    return np.stack([a, np.cross(n, a), n])


def racket_rebound(
    v_in: np.ndarray, spin_in: np.ndarray, n: np.ndarray, v_r: np.ndarray, e: float, mu: float
) -> tuple[np.ndarray, np.ndarray]:
    """Nakashima's table rebound seen from a racket translating at v_r with face normal n.

    Galilean shift to the racket's frame, rotate so that n is +z, apply the fixed-table matrices of
    reference_ball.nakashima_rebound, and go back.
    """
    rot = basis_with_z(n)
    u = rot @ (v_in - v_r)
    w = rot @ spin_in
    v_out, w_out, _ = nakashima_rebound(u[None], w[None], e, mu)
    return rot.T @ v_out[0] + v_r, rot.T @ w_out[0]


def quat_z_to(n: np.ndarray) -> np.ndarray:
    """(w, x, y, z) quaternions (k, 4) turning local +z onto the unit vectors n (k, 3) (not antiparallel)."""
    q = np.concatenate([1.0 + n[:, 2:3], np.cross(np.array([0.0, 0.0, 1.0]), n)], axis=1)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


# ---- racket impact ------------------------------------------------------------------------------------


def test_hit_without_friction_is_the_mirror_law() -> None:
    rng = np.random.default_rng(1)
    k = 500
    n = random_unit(rng, k)
    v_r = random_unit(rng, k) * rng.uniform(0.0, 12.0, k)[:, None]
    # Ball approaching the face: relative normal velocity -0.5..-30 m/s, any tangential part.
    tangential = np.cross(n, random_unit(rng, k)) * rng.uniform(0.0, 10.0, k)[:, None]
    v_in = v_r + tangential - rng.uniform(0.5, 30.0, k)[:, None] * n
    spin = random_unit(rng, k) * rng.uniform(0.0, 800.0, k)[:, None]
    expected = mirror_law(v_in, v_r, n, E)
    worst = 0.0
    for i in range(k):
        imp = racket.hit(tuple(v_in[i]), tuple(spin[i]), tuple(n[i]), tuple(v_r[i]), E, 0.0)
        worst = max(worst, float(np.linalg.norm(np.array(imp.vel_out) - expected[i])))
        # A frictionless push through the centre of a sphere cannot change its spin.
        np.testing.assert_allclose(imp.spin_out, spin[i], rtol=0, atol=1e-9)
    report(f"racket.hit, friction 0, {k} random impacts: worst |v_out - mirror law| {worst:.2e} m/s")
    assert worst < 1e-9


def test_hit_with_friction_is_nakashima_in_the_racket_frame() -> None:
    rng = np.random.default_rng(2)
    k = 400
    worst_v = worst_w = 0.0
    sliding = 0
    for _ in range(k):
        n = random_unit(rng, 1)[0]
        v_r = n * rng.uniform(-2.0, 12.0)  # the planner's rackets move along their normal
        v_in = v_r + np.cross(n, random_unit(rng, 1)[0]) * rng.uniform(0, 8) - rng.uniform(1, 25) * n
        spin = random_unit(rng, 1)[0] * rng.uniform(0.0, 600.0)
        mu = float(rng.choice([0.2, 0.35, 0.8]))
        imp = racket.hit(tuple(v_in), tuple(spin), tuple(n), tuple(v_r), E, mu)
        v_ref, w_ref = racket_rebound(v_in, spin, n, v_r, E, mu)
        worst_v = max(worst_v, float(np.linalg.norm(np.array(imp.vel_out) - v_ref)))
        worst_w = max(worst_w, float(np.linalg.norm(np.array(imp.spin_out) - w_ref)))
        u = v_in - v_r
        slip = u - (u @ n) * n + np.cross(spin, -R * n)
        sliding += 1.0 - 2.5 * mu * (1 + E) * abs(u @ n) / np.linalg.norm(slip) > 0
    report(
        f"racket.hit with friction vs Nakashima, {k} impacts ({sliding} sliding, {k - sliding} rolling): "
        f"worst {worst_v:.1e} m/s, {worst_w:.1e} rad/s"
    )
    assert 0 < sliding < k, "both regimes must be exercised"
    assert worst_v < 1e-9 and worst_w < 1e-6


@pytest.mark.parametrize("mu", [0.0, 0.2, PHYS.paddle_friction])
def test_solve_gives_the_asked_outgoing_velocity(mu: float) -> None:
    """The planner's envelope: incoming 1-10 m/s with up to 300 rad/s of spin, returns of 3-16 m/s."""
    rng = np.random.default_rng(3)
    k = 400
    errors = []
    for _ in range(k):
        v_in = np.array([rng.uniform(-10, -1), rng.uniform(-2.5, 2.5), rng.uniform(-3, 3)])
        spin = rng.uniform(-300.0, 300.0, 3)
        v_want = np.array([rng.uniform(3, 15), rng.uniform(-3, 3), rng.uniform(-1.5, 4.0)])
        imp = racket.solve(tuple(v_in), tuple(spin), tuple(v_want), E, mu)
        n, v_r = np.array(imp.normal), np.array(imp.racket_vel)
        assert abs(np.linalg.norm(n) - 1.0) < 1e-9
        assert np.linalg.norm(np.cross(v_r, n)) < 1e-9, "the racket moves along its normal"
        assert (v_in - v_r) @ n < 0, "the ball must approach the face"
        if mu == 0.0:
            v_out = mirror_law(v_in[None], v_r[None], n[None], E)[0]
            # Closed form (FACTS.md): n along v_out - v_in, v_r.n = (v_out.n + e v_in.n) / (1 + e).
            d = v_want - v_in
            np.testing.assert_allclose(n, d / np.linalg.norm(d), atol=1e-9)
            assert v_r @ n == pytest.approx((v_want @ n + E * (v_in @ n)) / (1 + E), abs=1e-9)
        else:
            v_out, _ = racket_rebound(v_in, spin, n, v_r, E, mu)
        errors.append(float(np.linalg.norm(v_out - v_want)))
    errors = np.array(errors)
    report(
        f"racket.solve, friction {mu}: {k} cases, worst |v_out - asked| {errors.max():.2e} m/s, "
        f"{int((errors > 1e-3).sum())} beyond 1e-3"
    )
    assert errors.max() < 1e-3


def test_solve_with_a_brush_moves_the_racket_along_its_face_and_still_gives_the_outgoing_velocity() -> None:
    """A brush of 6 m/s up (topspin): the racket's velocity off its normal is the brush's part in the face's
    plane, and the independent rebound model (Nakashima's, from the racket's frame) gives the asked velocity."""
    rng = np.random.default_rng(5)
    brush = np.array([0.0, 0.0, 6.0])
    worst = 0.0
    for _ in range(100):
        v_in = np.array([rng.uniform(-10, -2), rng.uniform(-2, 2), rng.uniform(-3, 1)])
        spin = rng.uniform(-150.0, 150.0, 3)
        v_want = np.array([rng.uniform(5, 12), rng.uniform(-2, 2), rng.uniform(0.5, 3.0)])
        imp = racket.solve(
            tuple(v_in), tuple(spin), tuple(v_want), E, PHYS.paddle_friction, brush=tuple(brush)
        )
        n, v_r = np.array(imp.normal), np.array(imp.racket_vel)
        tangential = v_r - (v_r @ n) * n
        np.testing.assert_allclose(tangential, brush - (brush @ n) * n, atol=1e-9)
        v_out, _ = racket_rebound(v_in, spin, n, v_r, E, PHYS.paddle_friction)
        worst = max(worst, float(np.linalg.norm(v_out - v_want)))
    report(f"racket.solve with a 6 m/s brush: worst |v_out - asked| {worst:.2e} m/s")
    assert worst < 1e-3


# ---- planner ------------------------------------------------------------------------------------------


def test_ballistic_velocity_reaches_the_point_in_vacuum() -> None:
    rng = np.random.default_rng(4)
    for _ in range(200):
        p0 = rng.uniform([-2.0, -1.0, 0.8], [-0.5, 1.0, 1.4])
        p1 = rng.uniform([0.2, -0.8, 0.7], [1.5, 0.8, 0.9])
        t = rng.uniform(0.1, 1.5)
        v = np.array(ballistic_velocity(tuple(p0), tuple(p1), t))
        # p(t) = p0 + v t - 1/2 g t^2 z
        reached = p0 + v * t - np.array([0.0, 0.0, 0.5 * G * t * t])
        np.testing.assert_allclose(reached, p1, rtol=0, atol=1e-12)


def _planned_returns(n_launches: int, seed: int) -> tuple[list, int]:
    planner = RacketPlanner(PHYS)
    launcher = BallLauncher(receiver=0)
    rng = np.random.default_rng(seed)
    plans = []
    for _ in range(n_launches):
        launch = launcher.sample(rng)
        at_hit = planner.hit_point(BallState(0.0, launch.pos, launch.vel, launch.spin), player=0)
        if at_hit is None:
            continue
        target = (float(rng.uniform(0.45, 1.1)), float(rng.uniform(-0.5, 0.5)))
        plan = planner.plan_return(at_hit, target)
        if plan is not None:
            plans.append(plan)
    return plans, n_launches


def test_planned_landing_agrees_with_the_ball_world() -> None:
    plans, drawn = _planned_returns(26, seed=5)
    assert len(plans) >= 20, f"only {len(plans)} of {drawn} launched balls could be planned"
    k = len(plans)
    back = 4  # substeps before the planned contact
    d = back * PHYS.timestep_s
    drag_per_m = 0.5 * PHYS.drag_coefficient * 1.2 * math.pi * R * R / BALL.mass_kg
    ball_p, ball_v, spin, pad_p, pad_v, normal = [], [], [], [], [], []
    for plan in plans:
        s = plan.ball_at_hit
        p, v = np.array(s.pos), np.array(s.vel)
        # Back the ball off d along its flight (gravity and drag, constant over 3.3 ms).
        a = np.array([0.0, 0.0, -G]) - drag_per_m * np.linalg.norm(v) * v
        v0 = v - a * d
        ball_p.append(p - v0 * d - 0.5 * a * d * d)
        ball_v.append(v0)
        spin.append(s.spin)
        n = np.array(plan.impact.normal)
        v_r = np.array(plan.impact.racket_vel)
        # The paddle's face touches the ball along the normal at the planned time.
        centre = p - (R + PADDLE.blade_half_thickness_m) * n
        pad_p.append(centre - v_r * d)
        pad_v.append(v_r)
        normal.append(n)
    world = BallWorld(k, n_paddles=1, physics=PHYS)
    ids = np.arange(k)
    world.set_paddle(0, ids, np.array(pad_p), quat_z_to(np.array(normal)), np.array(pad_v), np.zeros((k, 3)))
    world.set_ball(ids, np.array(ball_p), np.array(ball_v), np.array(spin))
    contacts: dict[int, list] = {i: [] for i in range(k)}
    for _ in range(200):  # 2 s in blocks of 10 ms
        c = world.advance(12)
        for j, env in enumerate(c.env):
            contacts[int(env)].append((int(c.surface[j]), float(c.t_s[j]), c.pos[j].copy()))
        if all(any(s == SURFACE_TABLE for s, _, _ in cs) for cs in contacts.values()):
            break
    errors, t_err = [], []
    for i, plan in enumerate(plans):
        cs = contacts[i]
        assert cs and cs[0][0] == SURFACE_PADDLE0, f"ball {i}: first contact {cs[:1]}, expected the paddle"
        t_err.append(abs(cs[0][1] - d))
        table = [c for c in cs if c[0] == SURFACE_TABLE]
        assert table, f"ball {i} never came down on the table"
        assert all(c[0] == SURFACE_PADDLE0 for c in cs[: cs.index(table[0])]), f"ball {i}: {cs}"
        land = table[0][2]
        assert land[0] > 0, f"ball {i} landed on its own half at {land}"
        errors.append(math.dist(land[:2], plan.predicted_landing_xy))
    errors = np.array(errors)
    report(
        f"planner vs ball world, {k} returns of launched balls: landing miss mean {100 * errors.mean():.2f} cm, "
        f"worst {100 * errors.max():.2f} cm; contact time off by at most {1e3 * max(t_err):.2f} ms"
    )
    assert max(t_err) <= 1.5 * PHYS.timestep_s
    assert errors.max() < 0.03


# ---- launcher -----------------------------------------------------------------------------------------


def _launches(n_each: int, seed: int) -> list[tuple[int, LaunchSpec, object]]:
    rng = np.random.default_rng(seed)
    out = []
    for spec in (LaunchSpec(), HARD_LAUNCH):
        for receiver in (0, 1):
            launcher = BallLauncher(receiver, spec)
            out += [(receiver, spec, launcher.sample(rng)) for _ in range(n_each)]
    return out


def test_launched_balls_land_on_the_drawn_point() -> None:
    launches = _launches(55, seed=6)  # 220 balls
    k = len(launches)
    for receiver, spec, launch in launches:
        # The drawn point lies on the receiver's court, within the spec's ranges.
        x, y = launch.landing_xy
        toward = -1.0 if receiver == 0 else 1.0
        assert x * toward > 0 and launch.pos[0] * toward < 0
        assert spec.landing_depth_m[0] <= abs(x) <= spec.landing_depth_m[1] <= TABLE.half_length_m
        assert spec.landing_y_m[0] <= y <= spec.landing_y_m[1] and abs(y) <= TABLE.half_width_m
    world = BallWorld(k, n_paddles=0, physics=PHYS)
    world.set_ball(
        np.arange(k),
        np.array([lc.pos for _, _, lc in launches]),
        np.array([lc.vel for _, _, lc in launches]),
        np.array([lc.spin for _, _, lc in launches]),
    )
    first: dict[int, tuple[int, np.ndarray]] = {}
    for _ in range(150):
        c = world.advance(12)
        for j, env in enumerate(c.env):
            first.setdefault(int(env), (int(c.surface[j]), c.pos[j].copy()))
        if len(first) == k:
            break
    assert len(first) == k
    errors = []
    for i, (receiver, _, launch) in enumerate(launches):
        surface, pos = first[i]
        assert surface == SURFACE_TABLE, f"launch {i}: first contact on surface {surface}, not the table"
        assert (pos[0] < 0) == (receiver == 0), f"launch {i} landed on the launcher's half"
        errors.append(math.dist(pos[:2], launch.landing_xy))
    errors = np.array(errors)
    report(
        f"launcher, {k} balls (default and HARD_LAUNCH): landing miss mean {100 * errors.mean():.2f} cm, "
        f"99th percentile {100 * np.percentile(errors, 99):.2f} cm, worst {100 * errors.max():.2f} cm"
    )
    assert errors.max() < 0.02


def test_topspin_dips_and_backspin_floats() -> None:
    rng = np.random.default_rng(7)
    launches = [BallLauncher(0, LaunchSpec()).sample(rng) for _ in range(100)]
    launches += [BallLauncher(1, HARD_LAUNCH).sample(rng) for _ in range(100)]
    k = len(launches)
    pos = np.array([lc.pos for lc in launches])
    vel = np.array([lc.vel for lc in launches])
    spin = np.array([lc.spin for lc in launches])
    # Twins: the same ball with and without spin.
    world = BallWorld(2 * k, n_paddles=0, physics=PHYS)
    world.set_ball(
        np.arange(2 * k), np.vstack([pos, pos]), np.vstack([vel, vel]), np.vstack([spin, 0 * spin])
    )
    t = 0.1
    c = world.advance(round(t / PHYS.timestep_s))
    assert len(c.env) == 0, "no ball may touch anything in the first 0.1 s"
    dz = world.ball_pos[:k, 2] - world.ball_pos[k:, 2]
    # Net spin force rho V (C_M - 1/2) (w x v) (docs/physics.md); its vertical part at launch.
    k_m = 1.2 * (4.0 / 3.0 * math.pi * R**3) * (PHYS.magnus_coefficient - 0.5) / BALL.mass_kg
    a_lift = k_m * np.cross(spin, vel)[:, 2]
    expected = 0.5 * a_lift * t * t
    # Topspin about z x h (h the horizontal flight direction): (w x v)_z = -top |v_h| < 0.
    h = vel[:, :2] / np.linalg.norm(vel[:, :2], axis=1, keepdims=True)
    top = -spin[:, 0] * h[:, 1] + spin[:, 1] * h[:, 0]
    felt = np.abs(expected) > 5e-4
    assert np.all(np.sign(a_lift[felt]) == -np.sign(top[felt]))
    assert np.all(np.sign(dz[felt]) == np.sign(a_lift[felt])), "spin moved the ball against w x v"
    assert np.all(dz[(top > 20) & felt] < 0) and np.all(dz[(top < -20) & felt] > 0)
    big = np.abs(expected) > 3e-3
    ratio = dz[big] / expected[big]
    report(
        f"spin vs no-spin twins after {t} s: {int((top > 20).sum())} topspin, {int((top < -20).sum())} backspin; "
        f"dz / (1/2 a_Magnus t^2) in [{ratio.min():.3f}, {ratio.max():.3f}] over {big.sum()}"
    )
    # Drag slows the ball (and with it the Magnus force) by 5-20 % over 0.1 s.
    assert big.sum() > 50 and 0.75 < ratio.min() and ratio.max() < 1.02


def test_landing_is_the_flight_models_midpoint_steps_down_to_table_height() -> None:
    """`landing` (written out on scalars for speed) against the model's own `step`, 8 ms at a time, the
    crossing of the net plane and of table height interpolated on the step: the same numbers."""
    from sim_backend.ballistics.flight import CONTACT_Z_M, Aero, landing, step
    from sim_backend.world.dimensions import NET

    aero = Aero.from_physics(BallPhysics())
    rng = np.random.default_rng(3)
    for _ in range(200):
        start = BallState(
            float(rng.uniform(0, 1)),
            tuple(rng.uniform((-1.6, -0.8, 0.8), (-0.5, 0.8, 1.3))),
            tuple(rng.uniform((1, -3, -4), (25, 3, 5))),
            tuple(rng.uniform((-400, -400, -200), (400, 400, 200))),
        )
        p, v, w, t, clear, want = start.pos, start.vel, start.spin, start.t_s, -math.inf, None
        for _ in range(500):
            p2, v2, w2 = step(aero, p, v, w, 0.008)
            if p[0] * p2[0] <= 0 < abs(p[0] - p2[0]):
                f = p[0] / (p[0] - p2[0])
                clear = p[2] + f * (p2[2] - p[2]) - BALL.radius_m - (TABLE.surface_z_m + NET.height_m)
            if p2[2] < CONTACT_Z_M <= p[2] and v2[2] < 0:
                f = (p[2] - CONTACT_Z_M) / (p[2] - p2[2])
                want = (t + f * 0.008, [p[i] + f * (p2[i] - p[i]) for i in (0, 1)], w2)
                break
            p, v, w, t = p2, v2, w2, t + 0.008
        got, clearance = landing(start, aero=aero)
        assert want is not None and got is not None
        assert got.t_s == pytest.approx(want[0], abs=1e-12)
        assert list(got.pos[:2]) == pytest.approx(want[1], abs=1e-12)
        assert got.pos[2] == CONTACT_Z_M and list(got.spin) == pytest.approx(list(want[2]), abs=1e-9)
        assert clearance == pytest.approx(clear, abs=1e-12)
