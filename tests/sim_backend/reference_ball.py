"""Reference ball physics written apart from the simulator: RK4 flight and the Nakashima (2010) rebound.

Nothing here imports sim_backend.world.ball_world or sim_backend.world.contact: the formulas are those stated in
docs/physics.md (MuJoCo's ellipsoid fluid model reduced to a sphere) and the rebound matrices of
Nakashima et al., "Modeling of rebound phenomenon of a rigid ball with friction and elastic effects"
(ACC 2010), with the thin-shell inertia I = 2/3 m r^2. Vectors are numpy arrays of shape (n, 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_backend.world.dimensions import AIR, BALL, GRAVITY_MPS2


@dataclass(frozen=True)
class Aero:
    """Sphere in air: geometry, air and the three dimensionless coefficients of docs/physics.md."""

    radius_m: float = BALL.radius_m
    mass_kg: float = BALL.mass_kg
    # Thin shell: I = k m r^2 with k = 2/3.
    inertia_ratio: float = 2.0 / 3.0
    density_kgpm3: float = AIR.density_kgpm3
    viscosity_pas: float = AIR.viscosity_pas
    drag_coefficient: float = 0.45
    # Net Magnus coefficient C_M - 1/2 (MuJoCo's C_M = 0.875 less its added-mass term).
    lift_coefficient: float = 0.375
    angular_drag_coefficient: float = 0.075
    gravity_mps2: float = GRAVITY_MPS2

    @property
    def inertia_kgm2(self) -> float:
        return self.inertia_ratio * self.mass_kg * self.radius_m**2

    @property
    def volume_m3(self) -> float:
        return 4.0 / 3.0 * np.pi * self.radius_m**3

    def linear_drag_coefs(self) -> tuple[float, float]:
        """(Stokes 6 pi mu r, quadratic 1/2 rho C_D pi r^2): F_drag = -(a + b |v|) v."""
        r = self.radius_m
        return (
            6.0 * np.pi * self.viscosity_pas * r,
            0.5 * self.density_kgpm3 * self.drag_coefficient * np.pi * r * r,
        )

    def angular_drag_coefs(self) -> tuple[float, float]:
        """(Stokes 8 pi mu r^3, quadratic 8 pi/15 rho C_w r^5): torque = -(a + b |w|) w."""
        r = self.radius_m
        return (
            8.0 * np.pi * self.viscosity_pas * r**3,
            8.0 * np.pi / 15.0 * self.density_kgpm3 * self.angular_drag_coefficient * r**5,
        )

    @property
    def magnus_gain(self) -> float:
        """k_M in F_M = k_M (w x v): rho V (C_M - 1/2)."""
        return self.density_kgpm3 * self.volume_m3 * self.lift_coefficient


def derivatives(state: np.ndarray, aero: Aero, vacuum: bool = False) -> np.ndarray:
    """d/dt of states (n, 9) = [position, velocity, angular velocity] under gravity and the air model."""
    vel, spin = state[:, 3:6], state[:, 6:9]
    acc = np.zeros_like(vel)
    acc[:, 2] -= aero.gravity_mps2
    dspin = np.zeros_like(spin)
    if not vacuum:
        a, b = aero.linear_drag_coefs()
        speed = np.linalg.norm(vel, axis=1, keepdims=True)
        force = -(a + b * speed) * vel + aero.magnus_gain * np.cross(spin, vel)
        acc += force / aero.mass_kg
        ta, tb = aero.angular_drag_coefs()
        rate = np.linalg.norm(spin, axis=1, keepdims=True)
        dspin = -(ta + tb * rate) * spin / aero.inertia_kgm2
    return np.concatenate([vel, acc, dspin], axis=1)


def rk4_step(state: np.ndarray, h_s: float, aero: Aero = Aero(), vacuum: bool = False) -> np.ndarray:
    """One classical Runge-Kutta step of length `h_s` for states (n, 9)."""
    k1 = derivatives(state, aero, vacuum)
    k2 = derivatives(state + 0.5 * h_s * k1, aero, vacuum)
    k3 = derivatives(state + 0.5 * h_s * k2, aero, vacuum)
    k4 = derivatives(state + h_s * k3, aero, vacuum)
    return state + h_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_flight(
    pos: np.ndarray,
    vel: np.ndarray,
    spin: np.ndarray,
    n_samples: int,
    sample_dt_s: float,
    substeps: int = 10,
    aero: Aero = Aero(),
    vacuum: bool = False,
) -> np.ndarray:
    """States (n_samples + 1, n, 9) at times 0, dt, ..., each interval split into `substeps` RK4 steps."""
    state = np.concatenate([np.atleast_2d(pos), np.atleast_2d(vel), np.atleast_2d(spin)], axis=1).astype(
        float
    )
    h = sample_dt_s / substeps
    out = [state.copy()]
    for _ in range(n_samples):
        for _ in range(substeps):
            state = rk4_step(state, h, aero, vacuum)
        out.append(state.copy())
    return np.stack(out)


def _step_until(state: np.ndarray, crossed, h_s: float, aero: Aero) -> np.ndarray:
    """Step one state (1, 9) until `crossed(state)`; return the state there, refined to h_s / 1000."""
    for h in (h_s, h_s / 1000.0):
        while True:
            nxt = rk4_step(state, h, aero)
            if crossed(nxt):
                break
            state = nxt
    return nxt


def drop_rebound_apex_m(
    drop_height_m: float, restitution: float, aero: Aero = Aero(), h_s: float = 1e-4
) -> float:
    """Apex of the ball's bottom after one bounce from `drop_height_m` (bottom above surface), drag included.

    The bounce is instantaneous (v_z -> -e v_z) at the moment the bottom reaches the surface.
    """
    r = aero.radius_m
    state = np.array([[0.0, 0.0, drop_height_m + r, 0, 0, 0, 0, 0, 0]])
    impact = _step_until(state, lambda s: s[0, 2] <= r, h_s, aero)
    state = np.array([[0.0, 0.0, r, 0, 0, -restitution * impact[0, 5], 0, 0, 0]])
    apex = _step_until(state, lambda s: s[0, 5] <= 0.0, h_s, aero)
    return float(apex[0, 2] - r)


# ---- Nakashima (2010) table rebound --------------------------------------------------------------


def nakashima_alpha(
    v_in: np.ndarray, spin_in: np.ndarray, restitution: float, friction: float, radius_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Friction parameter alpha = mu (1 + e) |v_z| / |v_s| and the contact-point slip v_s (table normal +z)."""
    slip = np.stack([v_in[:, 0] - radius_m * spin_in[:, 1], v_in[:, 1] + radius_m * spin_in[:, 0]], axis=1)
    slip_speed = np.linalg.norm(slip, axis=1)
    alpha = friction * (1.0 + restitution) * np.abs(v_in[:, 2]) / np.maximum(slip_speed, 1e-12)
    return alpha, slip


def nakashima_rebound(
    v_in: np.ndarray,
    spin_in: np.ndarray,
    restitution: float,
    friction: float,
    radius_m: float = BALL.radius_m,
    inertia_ratio: float = 2.0 / 3.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Outgoing (velocity, spin, sliding?) of balls hitting a fixed horizontal table (normal +z).

    v_out = A_v v_in + B_v w_in,  w_out = A_w v_in + B_w w_in, with, for I = k m r^2,
      A_v = diag(1-a, 1-a, -e),   B_v = [[0, a r, 0], [-a r, 0, 0], [0, 0, 0]],
      A_w = [[0, -a/(k r), 0], [a/(k r), 0, 0], [0, 0, 0]],   B_w = diag(1 - a/k, 1 - a/k, 1).
    Sliding (1 - (1 + 1/k) alpha > 0, i.e. 1 - 2.5 alpha for the hollow ball): a = alpha.
    Rolling (otherwise; the slip ends within the impact): a = k/(1+k) = 2/5 for the hollow ball,
    which gives Nakashima's 3/5, 2r/5, 3/(5r), 2/5 entries.
    """
    v_in = np.atleast_2d(np.asarray(v_in, dtype=float))
    spin_in = np.atleast_2d(np.asarray(spin_in, dtype=float))
    k, r, e = inertia_ratio, radius_m, restitution
    alpha, _ = nakashima_alpha(v_in, spin_in, e, friction, r)
    sliding = 1.0 - (1.0 + 1.0 / k) * alpha > 0.0
    a = np.where(sliding, alpha, k / (1.0 + k))
    n = len(a)
    zero = np.zeros(n)
    one = np.ones(n)
    a_v = np.stack(
        [
            np.stack([1 - a, zero, zero], -1),
            np.stack([zero, 1 - a, zero], -1),
            np.stack([zero, zero, -e * one], -1),
        ],
        -2,
    )
    b_v = np.stack(
        [
            np.stack([zero, a * r, zero], -1),
            np.stack([-a * r, zero, zero], -1),
            np.stack([zero, zero, zero], -1),
        ],
        -2,
    )
    a_w = np.stack(
        [
            np.stack([zero, -a / (k * r), zero], -1),
            np.stack([a / (k * r), zero, zero], -1),
            np.stack([zero, zero, zero], -1),
        ],
        -2,
    )
    b_w = np.stack(
        [
            np.stack([1 - a / k, zero, zero], -1),
            np.stack([zero, 1 - a / k, zero], -1),
            np.stack([zero, zero, one], -1),
        ],
        -2,
    )
    v_out = np.einsum("nij,nj->ni", a_v, v_in) + np.einsum("nij,nj->ni", b_v, spin_in)
    w_out = np.einsum("nij,nj->ni", a_w, v_in) + np.einsum("nij,nj->ni", b_w, spin_in)
    return v_out, w_out, sliding


def mirror_law(v_in: np.ndarray, v_racket: np.ndarray, normal: np.ndarray, restitution: float) -> np.ndarray:
    """Frictionless racket rebound: v_out = v_in,t + (v_r.n) n + e [(v_r.n) - (v_in.n)] n."""
    vin_n = np.sum(v_in * normal, axis=-1, keepdims=True)
    vr_n = np.sum(v_racket * normal, axis=-1, keepdims=True)
    v_t = v_in - vin_n * normal
    return v_t + vr_n * normal + restitution * (vr_n - vin_n) * normal
