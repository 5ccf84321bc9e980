"""Ball-racket impact: the forward model the ball world realises, and its inverse for planners.

Forward: the normal relative velocity reverses with the racket's restitution e (MuJoCo's contact),
then Coulomb friction acts on the contact point's slip (sim_backend.world.contact). With friction off this
is the mirror law of FACTS.md: v_out = v_in,t + (v_r.n) n + e [(v_r.n) - (v_in.n)] n.
Inverse: the racket normal n and normal speed s (racket velocity s n) that send the ball out at a
wanted velocity; the mirror law solves it in closed form, and a few fixed-point corrections remove
what friction takes off the tangential velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_backend.world.dimensions import BALL

Vec = tuple[float, float, float]


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _norm(a: Vec) -> float:
    return math.sqrt(_dot(a, a))


@dataclass(frozen=True)
class Impact:
    """A racket impact: racket normal (unit, toward the ball) and velocity, and the ball's outcome."""

    normal: Vec
    racket_vel: Vec
    vel_out: Vec
    spin_out: Vec


def hit(
    vel_in: Vec, spin_in: Vec, normal: Vec, racket_vel: Vec, restitution: float, friction: float
) -> Impact:
    """Outgoing ball velocity and spin for a racket with `normal` moving at `racket_vel` (no racket spin)."""
    r = BALL.radius_m
    u = (vel_in[0] - racket_vel[0], vel_in[1] - racket_vel[1], vel_in[2] - racket_vel[2])
    un = _dot(u, normal)
    dvn = -(1.0 + restitution) * min(un, 0.0)
    lever = (-r * normal[0], -r * normal[1], -r * normal[2])
    wl = _cross(spin_in, lever)
    slip = tuple(u[i] - un * normal[i] + wl[i] for i in range(3))
    slip_speed = _norm(slip)
    mag = min(friction * dvn, slip_speed / 2.5)
    dvt = tuple(-mag * s / slip_speed for s in slip) if slip_speed > 1e-12 else (0.0, 0.0, 0.0)
    nxd = _cross(normal, dvt)
    vel_out = tuple(vel_in[i] + dvn * normal[i] + dvt[i] for i in range(3))
    spin_out = tuple(spin_in[i] - 1.5 / r * nxd[i] for i in range(3))
    return Impact(normal, racket_vel, vel_out, spin_out)


def mirror_inverse(vel_in: Vec, vel_out: Vec, restitution: float) -> tuple[Vec, float]:
    """Racket normal and normal speed that turn vel_in into vel_out by the frictionless mirror law."""
    d = (vel_out[0] - vel_in[0], vel_out[1] - vel_in[1], vel_out[2] - vel_in[2])
    length = _norm(d)
    if length < 1e-9:
        raise ValueError("outgoing velocity equals incoming velocity: no racket can do that")
    n = (d[0] / length, d[1] / length, d[2] / length)
    speed = (_dot(vel_out, n) + restitution * _dot(vel_in, n)) / (1.0 + restitution)
    return n, speed


def solve(
    vel_in: Vec, spin_in: Vec, vel_out: Vec, restitution: float, friction: float, iterations: int = 30,
    brush: Vec | None = None,
) -> Impact:  # fmt: skip
    """Racket normal and velocity (along the normal) whose impact gives `vel_out` despite friction.

    A rolling impact keeps only ~3/5 of a tangential aim correction, so the error shrinks by ~0.4 per
    iteration there: 8 iterations left up to 8 mm/s with heavy spin; 30 reach the 1e-4 m/s tolerance.
    `brush` (world, m/s): the racket also moves along its face by this vector's part in the face's plane
    (brushing the ball: spin), the normal and normal speed solved for `vel_out` with it.
    """
    aim = vel_out
    best: Impact | None = None
    for _ in range(iterations):
        n, s = mirror_inverse(vel_in, aim, restitution)
        v_r = (s * n[0], s * n[1], s * n[2])
        if brush is not None:
            bn = _dot(brush, n)
            v_r = tuple(v_r[i] + brush[i] - bn * n[i] for i in range(3))
        best = hit(vel_in, spin_in, n, v_r, restitution, friction)
        err = tuple(vel_out[i] - best.vel_out[i] for i in range(3))
        if _norm(err) < 1e-4:
            break
        aim = tuple(aim[i] + err[i] for i in range(3))
    assert best is not None
    return best
