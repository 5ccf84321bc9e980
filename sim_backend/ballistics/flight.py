"""Analytic ball prediction: the ball world's aerodynamics and table rebound, for planners and rewards.

Scalar pure-Python (one trajectory at a time is the planners' case, where numpy's per-call overhead
dominates). Same model as the simulator (docs/physics.md): quadratic drag, Magnus lift with MuJoCo's
effective coefficient, slow spin decay, and a table bounce with restitution plus Coulomb friction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_backend.world.dimensions import AIR, BALL, GRAVITY_MPS2, NET, TABLE
from sim_backend.world.physics import BallPhysics

Vec = tuple[float, float, float]

CONTACT_Z_M = TABLE.surface_z_m + BALL.radius_m


@dataclass(frozen=True)
class BallState:
    """Ball centre position (m), velocity (m/s) and world angular velocity (rad/s) at time t_s."""

    t_s: float
    pos: Vec
    vel: Vec
    spin: Vec


@dataclass(frozen=True)
class Aero:
    """Per-unit-mass coefficients of the flight model derived from BallPhysics."""

    drag_per_m: float  # a_drag = -drag_per_m |v| v
    lift_per_m: float  # a_lift = lift_per_m (w x v)
    stokes_per_s: float  # a_visc = -stokes_per_s v
    spin_decay: float  # dw/dt = -spin_decay |w| w (angular drag, per unit inertia)
    spin_visc_per_s: float

    @staticmethod
    def from_physics(physics: BallPhysics = BallPhysics()) -> Aero:
        r, m, rho, mu = BALL.radius_m, BALL.mass_kg, AIR.density_kgpm3, AIR.viscosity_pas
        area = math.pi * r * r
        volume = 4.0 / 3.0 * math.pi * r**3
        inertia = BALL.inertia_kgm2
        # MuJoCo's angular drag for a sphere: C_ang rho (8 pi r^5 / 15)... see docs/physics.md.
        ang = physics.angular_drag_coefficient * rho * math.pi * r**5 * 2.0 / 15.0 * 4.0
        return Aero(
            drag_per_m=0.5 * physics.drag_coefficient * rho * area / m,
            lift_per_m=physics.lift_coefficient * rho * volume / m,
            stokes_per_s=6.0 * math.pi * mu * r / m,
            spin_decay=ang / inertia,
            spin_visc_per_s=8.0 * math.pi * mu * r**3 / inertia,
        )


def _deriv(aero: Aero, v: Vec, w: Vec) -> tuple[Vec, Vec]:
    vx, vy, vz = v
    wx, wy, wz = w
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    k = aero.drag_per_m * speed + aero.stokes_per_s
    lx, ly, lz = wy * vz - wz * vy, wz * vx - wx * vz, wx * vy - wy * vx
    spin = math.sqrt(wx * wx + wy * wy + wz * wz)
    kw = aero.spin_decay * spin + aero.spin_visc_per_s
    a = (
        -k * vx + aero.lift_per_m * lx,
        -k * vy + aero.lift_per_m * ly,
        -GRAVITY_MPS2 - k * vz + aero.lift_per_m * lz,
    )
    return a, (-kw * wx, -kw * wy, -kw * wz)


def step(aero: Aero, p: Vec, v: Vec, w: Vec, dt: float) -> tuple[Vec, Vec, Vec]:
    """One midpoint (RK2) step of the flight model."""
    a1, dw1 = _deriv(aero, v, w)
    h = 0.5 * dt
    vm = (v[0] + h * a1[0], v[1] + h * a1[1], v[2] + h * a1[2])
    wm = (w[0] + h * dw1[0], w[1] + h * dw1[1], w[2] + h * dw1[2])
    a2, dw2 = _deriv(aero, vm, wm)
    p2 = (p[0] + dt * vm[0], p[1] + dt * vm[1], p[2] + dt * vm[2])
    v2 = (v[0] + dt * a2[0], v[1] + dt * a2[1], v[2] + dt * a2[2])
    w2 = (w[0] + dt * dw2[0], w[1] + dt * dw2[1], w[2] + dt * dw2[2])
    return p2, v2, w2


def _floats(v) -> Vec:
    return (float(v[0]), float(v[1]), float(v[2]))


def table_rebound(v: Vec, w: Vec, restitution: float, friction: float) -> tuple[Vec, Vec]:
    """Velocity and spin after a bounce on the table top (normal +z): Nakashima's sliding/rolling model."""
    r = BALL.radius_m
    sx, sy = v[0] - r * w[1], v[1] + r * w[0]  # slip of the contact point
    slip = math.hypot(sx, sy)
    jn = (1.0 + restitution) * abs(v[2])
    mag = min(friction * jn, slip / 2.5)
    dvx, dvy = (-mag * sx / slip, -mag * sy / slip) if slip > 1e-12 else (0.0, 0.0)
    # dw = -(1.5 / r) n x dv with n = z: (n x dv) = (-dvy, dvx, 0)
    return (v[0] + dvx, v[1] + dvy, -restitution * v[2]), (w[0] + 1.5 / r * dvy, w[1] - 1.5 / r * dvx, w[2])


def on_table(x: float, y: float) -> bool:
    return abs(x) <= TABLE.half_length_m and abs(y) <= TABLE.half_width_m


@dataclass(frozen=True)
class Bounce:
    state: BallState  # just before the bounce
    side: int


@dataclass
class Prediction:
    """A predicted trajectory: states every `dt_s`, and table bounces (at most `max_bounces`)."""

    states: list[BallState]
    bounces: list[Bounce]
    net_clearance_m: float | None  # ball bottom above the net top when crossing x = 0 (None: no crossing)


def predict(
    start: BallState,
    physics: BallPhysics = BallPhysics(),
    duration_s: float = 1.5,
    dt_s: float = 0.008,
    max_bounces: int = 2,
    aero: Aero | None = None,
) -> Prediction:
    """Fly the ball forward, bouncing on the table, until duration, the floor, or max_bounces bounces."""
    aero = aero or Aero.from_physics(physics)
    # Python floats: callers often pass numpy scalars, whose arithmetic is several times slower.
    p, v, w, t = _floats(start.pos), _floats(start.vel), _floats(start.spin), float(start.t_s)
    states = [start]
    bounces: list[Bounce] = []
    clearance = None
    t_end = start.t_s + duration_s
    while t < t_end and p[2] > BALL.radius_m:
        p2, v2, w2 = step(aero, p, v, w, dt_s)
        if clearance is None and p[0] * p2[0] <= 0.0 and p[0] != p2[0]:
            f = p[0] / (p[0] - p2[0])
            clearance = p[2] + f * (p2[2] - p[2]) - BALL.radius_m - (TABLE.surface_z_m + NET.height_m)
        if p2[2] < CONTACT_Z_M <= p[2] and v2[2] < 0:
            f = (p[2] - CONTACT_Z_M) / (p[2] - p2[2])
            pc = (p[0] + f * (p2[0] - p[0]), p[1] + f * (p2[1] - p[1]), CONTACT_Z_M)
            if on_table(pc[0], pc[1]):
                tc = t + f * dt_s
                vc = (v[0] + f * (v2[0] - v[0]), v[1] + f * (v2[1] - v[1]), v[2] + f * (v2[2] - v[2]))
                wc = w2
                bounces.append(Bounce(BallState(tc, pc, vc, wc), 0 if pc[0] < 0 else 1))
                states.append(BallState(tc, pc, vc, wc))
                if len(bounces) >= max_bounces:
                    break
                v, w = table_rebound(vc, wc, physics.table_restitution, physics.table_friction)
                p, t = pc, tc
                continue
        p, v, w, t = p2, v2, w2, t + dt_s
        states.append(BallState(t, p, v, w))
    return Prediction(states, bounces, clearance)


def landing(
    start: BallState, physics: BallPhysics = BallPhysics(), aero: Aero | None = None
) -> tuple[BallState | None, float]:
    """Where and when the ball first comes down to table height (on the table or not; None if never),
    and its clearance over the net on the way (ball bottom above the net top; -inf if it never crosses).

    The same midpoint steps as `step` (8 ms: within 1.5 mm of a 0.5 ms integration, measured), written
    out on scalars: the planners' face searches call this some 500 times per stroke planned, and the
    function calls and tuples of `step` and `_deriv`, on numpy scalars, were most of its time."""
    aero = aero or Aero.from_physics(physics)
    drag, stokes, lift = aero.drag_per_m, aero.stokes_per_s, aero.lift_per_m
    decay, visc = aero.spin_decay, aero.spin_visc_per_s
    px, py, pz = _floats(start.pos)  # numpy scalars' arithmetic is several times slower than floats'
    vx, vy, vz = _floats(start.vel)
    wx, wy, wz = _floats(start.spin)
    t = float(start.t_s)
    clearance = -math.inf
    dt = 0.008
    h = 0.5 * dt
    r, net_top = BALL.radius_m, TABLE.surface_z_m + NET.height_m
    g = GRAVITY_MPS2
    for _ in range(500):
        # _deriv at (v, w)
        k = drag * math.sqrt(vx * vx + vy * vy + vz * vz) + stokes
        kw = decay * math.sqrt(wx * wx + wy * wy + wz * wz) + visc
        ax = -k * vx + lift * (wy * vz - wz * vy)
        ay = -k * vy + lift * (wz * vx - wx * vz)
        az = -g - k * vz + lift * (wx * vy - wy * vx)
        # the midpoint
        mx, my, mz = vx + h * ax, vy + h * ay, vz + h * az
        nx, ny, nz = wx + h * (-kw * wx), wy + h * (-kw * wy), wz + h * (-kw * wz)
        k = drag * math.sqrt(mx * mx + my * my + mz * mz) + stokes
        kw = decay * math.sqrt(nx * nx + ny * ny + nz * nz) + visc
        ax = -k * mx + lift * (ny * mz - nz * my)
        ay = -k * my + lift * (nz * mx - nx * mz)
        az = -g - k * mz + lift * (nx * my - ny * mx)
        qx, qy, qz = px + dt * mx, py + dt * my, pz + dt * mz
        ux, uy, uz = vx + dt * ax, vy + dt * ay, vz + dt * az
        wx, wy, wz = wx + dt * (-kw * nx), wy + dt * (-kw * ny), wz + dt * (-kw * nz)
        if px * qx <= 0.0 and px != qx:
            f = px / (px - qx)
            clearance = pz + f * (qz - pz) - r - net_top
        if qz < CONTACT_Z_M <= pz and uz < 0:
            f = (pz - CONTACT_Z_M) / (pz - qz)
            state = BallState(
                t + f * dt,
                (px + f * (qx - px), py + f * (qy - py), CONTACT_Z_M),
                (vx + f * (ux - vx), vy + f * (uy - vy), vz + f * (uz - vz)),
                (wx, wy, wz),
            )
            return state, clearance
        px, py, pz, vx, vy, vz, t = qx, qy, qz, ux, uy, uz, t + dt
    return None, clearance
