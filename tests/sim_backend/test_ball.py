"""Ball world against independent references: ITTF drop, RK4 flights, Nakashima rebounds, paddles, tunnelling.

Every expected number comes from tests/sim_backend/reference_ball.py (written apart from the simulator)
or from the physics itself (ITTF bounce, restitution, the mirror law), never from the simulator's output.
Run with `-s` to see the measured worst cases.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sim_backend.skill.clip_format import paddle_normal
from sim_backend.world.ball_world import BallWorld, build_ball_model, quat_to_mat
from sim_backend.world.dimensions import BALL, GRAVITY_MPS2, PADDLE, TABLE
from sim_backend.world.physics import BallPhysics
from tests.sim_backend.reference_ball import (
    Aero,
    derivatives,
    drop_rebound_apex_m,
    mirror_law,
    nakashima_rebound,
    rk4_flight,
)

PHYS = BallPhysics()
AERO = Aero()
DT = PHYS.timestep_s
R = BALL.radius_m
CONTACT_Z = TABLE.surface_z_m + R
SURFACE_TABLE = 0
SURFACE_PADDLE0 = 3


def report(msg: str) -> None:
    print(f"\n[test_ball] {msg}")


def random_unit(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def random_quat(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products (n, 4) of (w, x, y, z) quaternions."""
    aw, av = a[:, :1], a[:, 1:]
    bw, bv = b[:, :1], b[:, 1:]
    w = aw * bw - np.sum(av * bv, axis=1, keepdims=True)
    return np.concatenate([w, aw * bv + bw * av + np.cross(av, bv)], axis=1)


def quat_z_to(n: np.ndarray) -> np.ndarray:
    """Quaternions (n, 4) turning local +z onto the unit vectors `n` (n, 3) (not antiparallel)."""
    q = np.concatenate([1.0 + n[:, 2:3], np.cross(np.array([0.0, 0.0, 1.0]), n)], axis=1)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def first_contacts(world: BallWorld, n_steps: int, before_step=None) -> dict[int, tuple]:
    """Step one substep at a time; per env its first contact.

    Each entry: (surface, vel_in, vel_out, spin_in, spin_out, step, live spin after the step).
    """
    first: dict[int, tuple] = {}
    for step in range(n_steps):
        if before_step is not None:
            before_step(step)
        c = world.advance(1)
        spin = world.ball_spin()
        for j, env in enumerate(c.env):
            if int(env) not in first:
                first[int(env)] = (
                    c.surface[j],
                    c.vel_in[j],
                    c.vel_out[j],
                    c.spin_in[j],
                    c.spin_out[j],
                    step,
                    spin[env],
                )
    return first


# ---- the stated model is the simulator's model ---------------------------------------------------


def test_reference_uses_ball_physics_defaults() -> None:
    assert AERO.drag_coefficient == PHYS.drag_coefficient
    assert AERO.lift_coefficient == pytest.approx(PHYS.lift_coefficient)
    assert AERO.angular_drag_coefficient == PHYS.angular_drag_coefficient
    assert AERO.inertia_kgm2 == pytest.approx(BALL.inertia_kgm2)


def test_mujoco_fluid_force_is_the_stated_sphere_model() -> None:
    # docs/physics.md reduces MuJoCo's ellipsoid model to a sphere; check MuJoCo agrees at random states.
    model = build_ball_model(0)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    for _ in range(20):
        v, w = rng.normal(size=3) * 12.0, rng.normal(size=3) * 300.0
        q = random_quat(rng, 1)
        rot = quat_to_mat(q)[0]
        data.qpos[:7] = [0.0, 0.0, 2.0, *q[0]]
        data.qvel[:6] = [*v, *(rot.T @ w)]
        mujoco.mj_forward(model, data)
        d = derivatives(np.array([[0.0, 0.0, 2.0, *v, *w]]), AERO)[0]
        force = (d[3:6] + np.array([0.0, 0.0, GRAVITY_MPS2])) * AERO.mass_kg
        torque = d[6:9] * AERO.inertia_kgm2
        np.testing.assert_allclose(data.qfrc_passive[:3], force, rtol=1e-5, atol=1e-10)
        np.testing.assert_allclose(rot @ data.qfrc_passive[3:6], torque, rtol=1e-5, atol=1e-14)


def test_reference_rk4_is_converged() -> None:
    pos, vel, spin = (
        np.array([[0.0, 0.0, 2.0]]),
        np.array([[25.0, 1.0, 2.0]]),
        np.array([[50.0, 550.0, 200.0]]),
    )
    coarse = rk4_flight(pos, vel, spin, 120, DT, substeps=10)[-1]
    fine = rk4_flight(pos, vel, spin, 120, DT, substeps=40)[-1]
    assert np.abs(coarse - fine)[0, :3].max() < 1e-7


def test_reference_nakashima_conserves_contact_angular_momentum() -> None:
    # Impulses act at the contact point, so I w + m (r n) x v about it is unchanged; rolling ends slip.
    rng = np.random.default_rng(5)
    v = random_unit(rng, 500) * rng.uniform(1.0, 20.0, 500)[:, None]
    v[:, 2] = -np.abs(v[:, 2])
    w = random_unit(rng, 500) * rng.uniform(0.0, 800.0, 500)[:, None]
    e, mu = PHYS.table_restitution, PHYS.table_friction
    v_out, w_out, sliding = nakashima_rebound(v, w, e, mu)
    up = np.array([0.0, 0.0, 1.0])

    def momentum(v_: np.ndarray, w_: np.ndarray) -> np.ndarray:
        return (AERO.inertia_kgm2 * w_ + AERO.mass_kg * R * np.cross(up, v_))[:, :2]

    np.testing.assert_allclose(momentum(v_out, w_out), momentum(v, w), atol=1e-12)
    slip_out = v_out[:, :2] + R * np.stack([-w_out[:, 1], w_out[:, 0]], axis=1)
    assert np.abs(slip_out[~sliding]).max() < 1e-9
    assert np.allclose(v_out[:, 2], -e * v[:, 2])
    assert 0 < sliding.sum() < len(sliding)


# ---- table drop ----------------------------------------------------------------------------------


def test_drop_from_30cm_rebounds_about_23cm() -> None:
    world = BallWorld(1, n_paddles=0)
    world.set_ball(0, [0.5, 0.2, CONTACT_Z + 0.30], [0.0, 0.0, 0.0])
    heights, bounces = [], []
    for step in range(900):  # 0.75 s: fall (~0.25 s), rise and fall (~0.45 s)
        c = world.advance(1)
        if len(c.env):
            assert c.surface[0] == SURFACE_TABLE
            bounces.append(step)
        heights.append(world.ball_pos[0, 2] - CONTACT_Z)
    assert len(bounces) >= 2, bounces
    apex = max(heights[bounces[0] : bounces[1]])
    expected = drop_rebound_apex_m(0.30, PHYS.table_restitution)
    report(
        f"drop 30 cm: apex {100 * apex:.2f} cm (RK4 reference with e={PHYS.table_restitution}: {100 * expected:.2f} cm)"
    )
    assert 0.22 <= apex <= 0.24
    assert abs(apex - expected) < 0.01


# ---- flights ---------------------------------------------------------------------------------------

FLIGHT_START = np.array([-1.0, 0.0, 2.0])  # far above the table: no contact
# name: (velocity, world spin); spins of 150 rad/s are ~24 rev/s, a strong club-level loop.
MATCH_CASES = {
    "no spin 8 m/s": ((8.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    "topspin 150": ((8.0, 0.0, 0.0), (0.0, 150.0, 0.0)),
    "backspin 150": ((8.0, 0.0, 0.0), (0.0, -150.0, 0.0)),
    "sidespin 150": ((8.0, 0.0, 0.0), (0.0, 0.0, 150.0)),
    "smash 25 m/s": ((25.0, 0.0, -2.0), (0.0, 100.0, 0.0)),
    "loop 12 m/s, 600 rad/s mixed": ((12.0, 1.0, 1.5), (50.0, 550.0, 200.0)),
    "lob 5 m/s": ((4.0, 0.5, 3.0), (0.0, -80.0, 40.0)),
    "spin decay top 150": ((5.0, 0.0, 3.0), (0.0, 150.0, 0.0)),
    "spin decay side 300": ((5.0, 0.0, 3.0), (0.0, 0.0, 300.0)),
}
FLIGHT_STEPS = 600  # 0.5 s
FLIGHT_PATH_M = 2.0


@pytest.fixture(scope="module")
def flights() -> dict[str, np.ndarray]:
    """Simulated and RK4 states (FLIGHT_STEPS + 1, n, 9) of every MATCH_CASES flight."""
    vel = np.array([v for v, _ in MATCH_CASES.values()])
    spin = np.array([w for _, w in MATCH_CASES.values()])
    n = len(vel)
    pos = np.tile(FLIGHT_START, (n, 1))
    world = BallWorld(n, n_paddles=0)
    world.set_ball(np.arange(n), pos, vel, spin)
    sim = [np.concatenate([world.ball_pos, world.ball_vel, world.ball_spin()], axis=1)]
    # Fast flights reach the floor within 0.5 s: each test checks its window is contact-free.
    touched = np.full(n, FLIGHT_STEPS + 1)
    for step in range(1, FLIGHT_STEPS + 1):
        contacts = world.advance(1)
        touched[contacts.env] = np.minimum(touched[contacts.env], step)
        sim.append(np.concatenate([world.ball_pos, world.ball_vel, world.ball_spin()], axis=1))
    ref = rk4_flight(pos, vel, spin, FLIGHT_STEPS, DT, substeps=10)  # RK4 step DT/10 = 83 us
    vac = rk4_flight(pos, vel, spin, FLIGHT_STEPS, DT, substeps=1, vacuum=True)
    return {"sim": np.stack(sim), "ref": ref, "vacuum": vac, "touched": touched}


def flight(flights: dict[str, np.ndarray], name: str, n_samples: int | None = None) -> tuple[np.ndarray, ...]:
    """(sim, RK4, vacuum) states of one flight, checked free of contacts over its first `n_samples`."""
    i = list(MATCH_CASES).index(name)
    n_samples = FLIGHT_STEPS + 1 if n_samples is None else n_samples
    assert flights["touched"][i] >= n_samples, (
        f"flight '{name}' touched something at substep {flights['touched'][i]}"
    )
    return flights["sim"][:, i], flights["ref"][:, i], flights["vacuum"][:, i]


def first_path_samples(traj: np.ndarray, length_m: float) -> int:
    """Number of samples of trajectory (T, 9) whose path length from the start is at most `length_m`."""
    path = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(traj[:, :3], axis=0), axis=1))])
    return int(np.sum(path <= length_m))


@pytest.mark.parametrize("name", [k for k in MATCH_CASES if not k.startswith("spin decay")])
def test_flight_matches_rk4_within_1cm_over_2m(flights, name: str) -> None:
    _, ref, _ = flight(flights, name, 0)
    m = first_path_samples(ref, FLIGHT_PATH_M)
    sim, ref, _ = flight(flights, name, m)
    err = np.linalg.norm(sim[:m, :3] - ref[:m, :3], axis=1)
    spin_err = np.linalg.norm(sim[:m, 6:9] - ref[:m, 6:9], axis=1).max()
    report(
        f"flight '{name}': {m - 1} substeps over 2 m, worst position error {1000 * err.max():.2f} mm, "
        f"worst spin error {spin_err:.4f} rad/s"
    )
    assert err.max() < 0.01
    assert spin_err < 0.01 * max(1.0, np.linalg.norm(ref[0, 6:9]))


def crossing_x(traj: np.ndarray, z_m: float) -> float:
    """x where trajectory (T, 9) first descends through height z_m (inf if it never does)."""
    below = np.nonzero(traj[:, 2] < z_m)[0]
    if len(below) == 0:
        return np.inf
    j = below[0]
    f = (traj[j - 1, 2] - z_m) / (traj[j - 1, 2] - traj[j, 2])
    return float(traj[j - 1, 0] + f * (traj[j, 0] - traj[j - 1, 0]))


def test_spin_effects_against_no_spin_flight(flights) -> None:
    flat, top, back, side = (
        flight(flights, k)[0] for k in ("no spin 8 m/s", "topspin 150", "backspin 150", "sidespin 150")
    )
    later = slice(20, None)  # from 17 ms on, once the paths have separated beyond round-off
    assert np.all(top[later, 2] < flat[later, 2]), "topspin should dip"
    assert np.all(back[later, 2] > flat[later, 2]), "backspin should float"
    plane = FLIGHT_START[2] - 0.25
    x_flat, x_top, x_back = crossing_x(flat, plane), crossing_x(top, plane), crossing_x(back, plane)
    report(
        f"landing x on z={plane:.2f} m: topspin {x_top:.3f}, no spin {x_flat:.3f}, backspin {x_back:.3f} m"
    )
    assert x_top < x_flat - 0.1
    assert x_back > x_flat + 0.1
    # Sidespin curves toward w x v: (0, 0, +w) on a ball flying +x points +y.
    v, w = (np.array(a) for a in MATCH_CASES["sidespin 150"])
    toward = np.cross(w, v) / np.linalg.norm(np.cross(w, v))
    m = first_path_samples(flight(flights, "sidespin 150")[1], FLIGHT_PATH_M)
    curve = (side[m - 1, :3] - flat[m - 1, :3]) @ toward
    report(
        f"sidespin after 2 m: {100 * curve:.1f} cm toward w x v, {100 * (side[m - 1, 2] - flat[m - 1, 2]):.2f} cm in height"
    )
    assert curve > 0.05
    assert abs(flat[m - 1, 1]) < 1e-9
    assert abs(side[m - 1, 2] - flat[m - 1, 2]) < 0.01  # w x v is horizontal here: no lift or dip


def test_drag_slows_the_ball_against_a_vacuum_parabola(flights) -> None:
    _, ref, _ = flight(flights, "no spin 8 m/s", 0)
    m = first_path_samples(ref, FLIGHT_PATH_M)
    sim, ref, vac = flight(flights, "no spin 8 m/s", m)
    shortfall = vac[m - 1, 0] - sim[m - 1, 0]
    expected = vac[m - 1, 0] - ref[m - 1, 0]
    speed_sim, speed_vac = np.linalg.norm(sim[m - 1, 3:6]), np.linalg.norm(vac[m - 1, 3:6])
    report(
        f"drag after {(m - 1) * DT:.3f} s: {100 * shortfall:.1f} cm short of vacuum (RK4 {100 * expected:.1f} cm), "
        f"speed {speed_sim:.2f} vs {speed_vac:.2f} m/s"
    )
    assert np.all(np.diff(np.linalg.norm(sim[:m, 3:5], axis=1)) < 0)  # horizontal speed only ever drops
    assert speed_sim < speed_vac - 1.0
    assert shortfall == pytest.approx(expected, rel=0.05)


@pytest.mark.parametrize("name", ["spin decay top 150", "spin decay side 300"])
def test_spin_decays_slowly(flights, name: str) -> None:
    sim, ref, _ = flight(flights, name)
    kept = np.linalg.norm(sim[-1, 6:9]) / np.linalg.norm(sim[0, 6:9])
    kept_ref = np.linalg.norm(ref[-1, 6:9]) / np.linalg.norm(ref[0, 6:9])
    report(
        f"'{name}': spin kept after {FLIGHT_STEPS * DT:.2f} s {100 * kept:.2f} % (RK4 {100 * kept_ref:.2f} %)"
    )
    assert 0.90 < kept < 0.995
    assert kept == pytest.approx(kept_ref, abs=0.002)


# ---- oblique table bounces -------------------------------------------------------------------------


def test_oblique_bounces_follow_nakashima() -> None:
    rng = np.random.default_rng(2010)
    e, mu = PHYS.table_restitution, PHYS.table_friction
    pool = 4000
    speed = rng.uniform(1.0, 20.0, pool)
    incidence = np.radians(rng.uniform(5.0, 80.0, pool))  # from the vertical
    azimuth = rng.uniform(0.0, 2 * np.pi, pool)
    vel = np.stack(
        [
            speed * np.sin(incidence) * np.cos(azimuth),
            speed * np.sin(incidence) * np.sin(azimuth),
            -speed * np.cos(incidence),
        ],
        axis=1,
    )
    spin = random_unit(rng, pool) * rng.uniform(0.0, 800.0, pool)[:, None]
    _, _, sliding = nakashima_rebound(vel, spin, e, mu)
    pick = np.concatenate([np.nonzero(sliding)[0][:150], np.nonzero(~sliding)[0][:150]])
    vel, spin = vel[pick], spin[pick]
    n = len(pick)
    side = rng.choice([-1.0, 1.0], n)
    # Start just above the table so the contact comes within a few substeps.
    pos = np.stack(
        [
            side * rng.uniform(0.3, 1.2, n),
            rng.uniform(-0.6, 0.6, n),
            CONTACT_Z + np.maximum(0.002, 2 * DT * -vel[:, 2]),
        ],
        axis=1,
    )
    world = BallWorld(n, n_paddles=0)
    world.set_ball(np.arange(n), pos, vel, spin)
    first = first_contacts(world, 12)
    assert sorted(first) == list(range(n))
    assert all(c[0] == SURFACE_TABLE for c in first.values())
    v_in = np.array([first[i][1] for i in range(n)])
    v_out = np.array([first[i][2] for i in range(n)])
    w_in = np.array([first[i][3] for i in range(n)])
    w_out = np.array([first[i][4] for i in range(n)])
    w_live = np.array([first[i][6] for i in range(n)])  # the ball's state, not just the record
    v_ref, w_ref, slid = nakashima_rebound(v_in, w_in, e, mu)
    v_err = np.linalg.norm(v_out - v_ref, axis=1) / np.linalg.norm(v_ref, axis=1)
    # 1 rad/s floor: spins the rolling case leaves near zero would make a relative error meaningless.
    w_scale = np.maximum(np.linalg.norm(w_ref, axis=1), 1.0)
    w_err = np.linalg.norm(w_out - w_ref, axis=1) / w_scale
    w_live_err = np.linalg.norm(w_live - w_ref, axis=1) / w_scale
    for label, m in (("sliding", slid), ("rolling", ~slid)):
        report(
            f"Nakashima {label}: {m.sum()} cases, worst velocity error {100 * v_err[m].max():.2f} %, "
            f"worst spin error {100 * w_err[m].max():.2f} % (live state {100 * w_live_err[m].max():.2f} %)"
        )
    assert slid.sum() >= 100 and (~slid).sum() >= 100
    assert v_err.max() < 0.10
    assert w_err.max() < 0.10
    assert w_live_err.max() < 0.10


# ---- paddle ----------------------------------------------------------------------------------------

PADDLE_AT = np.array([-2.5, 0.0, 2.0])  # behind the table's end, well above the floor


def test_stationary_paddle_face_on_restitution() -> None:
    speeds = np.array([1.0, 3.0, 5.0, 10.0, 20.0, 30.0, 35.0])
    normals = np.array([[-1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0], [1.0, 1.0, 1.0], [0.3, -0.2, -1.0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    s = np.repeat(speeds, len(normals))
    nrm = np.tile(normals, (len(speeds), 1))
    n = len(s)
    world = BallWorld(n, n_paddles=1)
    ids = np.arange(n)
    world.set_paddle(0, ids, PADDLE_AT, quat_z_to(nrm), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    gap = 0.003 + 2.5 * s * DT
    world.set_ball(
        ids, PADDLE_AT + nrm * (R + PADDLE.blade_half_thickness_m + gap[:, None]), -s[:, None] * nrm
    )
    first = first_contacts(world, 12)
    assert sorted(first) == list(range(n))
    assert all(c[0] == SURFACE_PADDLE0 for c in first.values())
    ratio = np.array([-(first[i][2] @ nrm[i]) / (first[i][1] @ nrm[i]) for i in range(n)])
    dev = ratio / PHYS.paddle_restitution - 1.0
    for v in speeds:
        m = s == v
        report(
            f"stationary paddle at {v:4.0f} m/s: normal speed ratio {ratio[m].min():.4f}..{ratio[m].max():.4f}"
        )
    report(
        f"stationary paddle: worst deviation from e={PHYS.paddle_restitution}: {100 * np.abs(dev).max():.2f} %"
    )
    assert np.abs(dev).max() < 0.03


def test_moving_paddle_follows_mirror_law_without_friction() -> None:
    rng = np.random.default_rng(77)
    physics = BallPhysics(paddle_friction=0.0)
    e = physics.paddle_restitution
    n = 300
    quat = random_quat(rng, n)
    nrm = paddle_normal(quat)
    v_paddle = random_unit(rng, n) * rng.uniform(0.0, 10.0, n)[:, None]
    w_paddle = random_unit(rng, n) * rng.uniform(0.0, 10.0, n)[:, None]
    # Ball aimed at the inner blade, approaching one face at 0-70 degrees from its normal.
    face = rng.choice([-1.0, 1.0], n)[:, None] * nrm
    tilt = np.radians(rng.uniform(0.0, 70.0, n))[:, None]
    t_dir = np.cross(face, random_unit(rng, n))
    t_dir /= np.linalg.norm(t_dir, axis=1, keepdims=True)
    rel_dir = -(np.cos(tilt) * face + np.sin(tilt) * t_dir)
    rel = rel_dir * rng.uniform(2.0, 30.0, n)[:, None]
    v_ball = v_paddle + rel
    radial = rng.uniform(0.0, 0.5 * PADDLE.blade_radius_m, n)[:, None] * random_unit(rng, n)
    radial -= np.sum(radial * face, axis=1, keepdims=True) * face
    # Back off along the relative path so the ball meets the face after ~2 substeps.
    back = (0.002 + 2.0 * np.linalg.norm(rel, axis=1) * DT) / np.cos(tilt[:, 0])
    start = PADDLE_AT + radial + face * (R + PADDLE.blade_half_thickness_m) - rel_dir * back[:, None]
    world = BallWorld(n, n_paddles=1, physics=physics)
    ids = np.arange(n)
    world.set_paddle(0, ids, PADDLE_AT, quat, v_paddle, w_paddle)
    world.set_ball(ids, start, v_ball)
    pre: dict[int, tuple[np.ndarray, ...]] = {}

    def snapshot(step: int) -> None:
        ppos, pquat = world.paddle_pose(0)
        pre[step] = (
            world.ball_pos.copy(),
            ppos.copy(),
            pquat.copy(),
            world.qvel[:, 6:9].copy(),
            world.qvel[:, 9:12].copy(),
        )

    first = first_contacts(world, 15, snapshot)
    hit = sorted(i for i, c in first.items() if c[0] == SURFACE_PADDLE0)
    assert len(hit) == n, f"only {len(hit)} of {n} balls hit the paddle"
    ratio_dev, tangential, spin_kick = [], [], []
    for i in hit:
        _, v_in, v_out, spin_in, _, step, spin_live = first[i]
        ball, ppos, pquat, pvel, pangvel_body = (a[i] for a in pre[step])
        prot = quat_to_mat(pquat)
        normal = prot[:, 2] * np.sign(face[i] @ prot[:, 2])
        # The blade point under the ball moves with the paddle's translation and spin.
        v_r = pvel + np.cross(prot @ pangvel_body, ball - R * normal - ppos)
        v_ref = mirror_law(v_in, v_r, normal, e)
        ratio_dev.append(-((v_out - v_r) @ normal) / ((v_in - v_r) @ normal) / e - 1.0)
        miss = v_out - v_ref
        tangential.append(np.linalg.norm(miss - (miss @ normal) * normal) / np.linalg.norm(v_in))
        # Frictionless: a normal force through the centre of a sphere cannot change its spin.
        spin_kick.append(np.linalg.norm(spin_live - spin_in))
    ratio_dev, tangential, spin_kick = np.array(ratio_dev), np.array(tangential), np.array(spin_kick)
    bad = np.abs(ratio_dev) > 0.03
    report(
        f"mirror law, {len(hit)} moving-paddle hits: worst relative normal-speed ratio deviation "
        f"{100 * np.abs(ratio_dev).max():.2f} % ({bad.sum()} beyond 3 %, median {100 * np.median(ratio_dev):.2f} %), "
        f"worst tangential miss {100 * tangential.max():.2f} % of |v_in|, worst spin change {spin_kick.max():.1f} rad/s"
    )
    assert np.abs(ratio_dev).max() < 0.03
    assert tangential.max() < 0.01
    assert spin_kick.max() < 1.0


# ---- tunnelling ------------------------------------------------------------------------------------

HIT_AFTER_STEPS = 12  # the planned moment of impact, in substeps (10 ms)
WATCH_STEPS = 30  # 25 ms: the approach, the impact and the way out
H = PADDLE.blade_half_thickness_m
RB = PADDLE.blade_radius_m


def rotvec_quat(rotvec: np.ndarray) -> np.ndarray:
    """(w, x, y, z) quaternions (n, 4) of rotation vectors (n, 3)."""
    angle = np.linalg.norm(rotvec, axis=1, keepdims=True)
    axis = np.divide(rotvec, angle, out=np.zeros_like(rotvec), where=angle > 0)
    return np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * axis], axis=1)


def in_blade_frame(ball: np.ndarray, paddle_pos: np.ndarray, paddle_quat: np.ndarray) -> np.ndarray:
    """Ball centres (n, 3) in the paddle frame: z along the blade normal, origin at the blade centre."""
    return np.einsum("nji,nj->ni", quat_to_mat(paddle_quat), ball - paddle_pos)


def paddle_impacts(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """Random ball-on-blade impacts: paddle and ball states at t = 0 that meet after HIT_AFTER_STEPS.

    Paddle: any orientation, speed up to 15 m/s in any direction, spin up to 30 rad/s. Ball: speed
    1-35 m/s in any direction closing on a face at most 80 degrees from its normal (steeper ones run
    along the blade and meet the rim first), aimed at a uniformly random point of the blade disc.
    Drag and the paddle's rotation during the approach are ignored, so some aims miss.
    """
    t = HIT_AFTER_STEPS * DT
    g = np.array([0.0, 0.0, -GRAVITY_MPS2])
    out: dict[str, list[np.ndarray]] = {}
    count = 0
    while count < n:
        m = 2 * n
        q_hit = random_quat(rng, m)
        rot = quat_to_mat(q_hit)
        normal = rot[:, :, 2]
        v_p = random_unit(rng, m) * rng.uniform(0.0, 15.0, m)[:, None]
        w_p = random_unit(rng, m) * rng.uniform(0.0, 30.0, m)[:, None]
        v_b = random_unit(rng, m) * rng.uniform(1.0, 35.0, m)[:, None]
        rel = v_b - v_p
        cos = np.sum(rel * normal, axis=1) / np.linalg.norm(rel, axis=1)
        side = -np.sign(cos)
        rho = RB * np.sqrt(rng.uniform(0.0, 1.0, m))
        phi = rng.uniform(0.0, 2 * np.pi, m)
        local = np.stack([rho * np.cos(phi), rho * np.sin(phi), side * H], axis=1)
        centre_hit = PADDLE_AT + np.einsum("nij,nj->ni", rot, local) + R * side[:, None] * normal
        state = {
            "paddle_pos": PADDLE_AT - v_p * t,
            "paddle_quat": quat_mul(rotvec_quat(-w_p * t), q_hit),
            "paddle_vel": v_p,
            "paddle_angvel": w_p,
            "ball_pos": centre_hit - v_b * t + 0.5 * g * t**2,
            "ball_vel": v_b - g * t,
        }
        start = in_blade_frame(state["ball_pos"], state["paddle_pos"], state["paddle_quat"])
        clear = (np.abs(start[:, 2]) > H + R) | (np.hypot(start[:, 0], start[:, 1]) > RB + R)
        ok = (np.abs(cos) > np.cos(np.radians(80.0))) & (np.linalg.norm(rel, axis=1) > 1.0) & clear
        for key, value in state.items():
            out.setdefault(key, []).append(value[ok])
        count += int(ok.sum())
    return {key: np.concatenate(value)[:n] for key, value in out.items()}


def test_no_tunnelling_through_the_paddle() -> None:
    n = 1000
    imp = paddle_impacts(np.random.default_rng(1234), n)
    world = BallWorld(n, n_paddles=1)
    ids = np.arange(n)
    world.set_paddle(0, ids, imp["paddle_pos"], imp["paddle_quat"], imp["paddle_vel"], imp["paddle_angvel"])
    world.set_ball(ids, imp["ball_pos"], imp["ball_vel"])
    track = [in_blade_frame(world.ball_pos, *world.paddle_pose(0))]
    hit = np.zeros(n, bool)
    other = np.zeros(n, bool)
    for _ in range(WATCH_STEPS):
        c = world.advance(1)
        hit[c.env[c.surface == SURFACE_PADDLE0]] = True
        other[c.env[c.surface != SURFACE_PADDLE0]] = True
        track.append(in_blade_frame(world.ball_pos, *world.paddle_pose(0)))
    track = np.stack(track)  # (WATCH_STEPS + 1, n, 3)
    radial = np.hypot(track[..., 0], track[..., 1])
    z = track[..., 2]
    # Through: the centre inside the blade's slab, or crossing the blade plane inside the disc.
    inside = ((np.abs(z) < H) & (radial < RB)).any(axis=0)
    flips = np.sign(z[1:]) != np.sign(z[:-1])
    f = np.clip(z[:-1] / np.where(flips, z[:-1] - z[1:], 1.0), 0.0, 1.0)[..., None]
    at_plane = track[:-1] + f * (track[1:] - track[:-1])
    crossed = (flips & (np.hypot(at_plane[..., 0], at_plane[..., 1]) < RB)).any(axis=0)
    through = inside | crossed
    # Deepest overlap of the ball with a face, among balls over the face.
    over_face = radial < RB
    depth = np.where(over_face, H + R - np.abs(z), -np.inf).max(axis=0)
    rim_passes = (flips & (np.hypot(at_plane[..., 0], at_plane[..., 1]) >= RB)).any(axis=0)
    report(
        f"paddle tunnelling: {hit.sum()} of {n} impacts hit the blade, {through.sum()} went through "
        f"({inside.sum()} inside the slab, {crossed.sum()} crossed the face); deepest overlap "
        f"{1000 * depth[hit].max():.2f} mm; {rim_passes.sum()} passed the plane outside the disc; "
        f"{other.sum()} touched anything else"
    )
    assert not other.any()
    assert hit.sum() >= 0.9 * n
    assert through.sum() == 0, np.nonzero(through)[0][:20]


def test_no_tunnelling_through_the_table() -> None:
    rng = np.random.default_rng(4321)
    n = 300
    speed = rng.uniform(1.0, 35.0, n)
    incidence = np.radians(rng.uniform(0.0, 80.0, n))
    azimuth = rng.uniform(0.0, 2 * np.pi, n)
    v_hit = np.stack(
        [
            speed * np.sin(incidence) * np.cos(azimuth),
            speed * np.sin(incidence) * np.sin(azimuth),
            -speed * np.cos(incidence),
        ],
        axis=1,
    )
    spin = random_unit(rng, n) * rng.uniform(0.0, 800.0, n)[:, None]
    aim = np.stack(
        [
            rng.choice([-1.0, 1.0], n) * rng.uniform(0.4, 1.3, n),
            rng.uniform(-0.7, 0.7, n),
            np.full(n, CONTACT_Z),
        ],
        axis=1,
    )
    t = HIT_AFTER_STEPS * DT
    g = np.array([0.0, 0.0, -GRAVITY_MPS2])
    world = BallWorld(n, n_paddles=0)
    world.set_ball(np.arange(n), aim - v_hit * t + 0.5 * g * t**2, v_hit - g * t, spin)
    track = [world.ball_pos.copy()]
    hit = np.zeros(n, bool)
    net = np.zeros(n, bool)
    for _ in range(WATCH_STEPS):
        c = world.advance(1)
        hit[c.env[c.surface == SURFACE_TABLE]] = True
        net[c.env[c.surface != SURFACE_TABLE]] = True
        track.append(world.ball_pos.copy())
    track = np.stack(track)
    over_table = (np.abs(track[..., 0]) < TABLE.half_length_m) & (np.abs(track[..., 1]) < TABLE.half_width_m)
    height = track[..., 2] - TABLE.surface_z_m  # of the centre above the playing surface
    below = (over_table & (height < 0.0)).any(axis=0)
    ends_below = track[-1, :, 2] < TABLE.surface_z_m
    depth = np.where(over_table, R - height, -np.inf).max(axis=0)
    leaving = world.ball_vel[:, 2] > 0
    report(
        f"table tunnelling: {hit.sum()} of {n} impacts hit the table (up to {speed[hit].max():.1f} m/s), "
        f"{(below | ends_below).sum()} went through, deepest overlap {1000 * depth[hit].max():.2f} mm, "
        f"{net.sum()} touched the net or floor first, {leaving[hit].sum()} of the hits leave upward"
    )
    assert hit.sum() >= 0.95 * n
    assert (below | ends_below).sum() == 0
    assert leaving[hit & ~net].all()
