"""Coulomb friction at a ball contact, as an impulse (the tangential half of the Nakashima model).

MuJoCo's convex contact model couples friction into the normal impulse: with spin, a sliding ball
left the table up to 60 % faster than e times its incoming normal speed (measured, docs/decisions.md).
So the ball world's contacts are frictionless in MuJoCo (which still gives restitution and stops
tunnelling) and the tangential impulse is applied here, right after the substep that held the contact.
"""

from __future__ import annotations

import numpy as np

from sim_backend.world.dimensions import BALL

# 1 + m r^2 / I for a thin shell (I = 2/3 m r^2): how much a tangential impulse changes the slip.
SHELL_SLIP_GAIN = 1.0 + 1.0 / (2.0 / 3.0)


def friction_impulse(
    v_rel: np.ndarray, spin: np.ndarray, normal: np.ndarray, normal_dv: np.ndarray, friction: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and spin changes (n, 3) from Coulomb friction at a contact.

    v_rel: ball velocity relative to the surface point before contact (n, 3); spin: ball angular
    velocity (n, 3); normal: unit normal from the surface to the ball (n, 3); normal_dv: normal
    velocity change the contact produced (n,), i.e. the normal impulse per unit mass; friction: mu (n,).
    The tangential impulse is mu times the normal one (sliding) unless that would reverse the slip of
    the contact point, in which case it just stops it (rolling).
    """
    r = BALL.radius_m
    vn = np.sum(v_rel * normal, axis=-1, keepdims=True)
    slip = v_rel - vn * normal + np.cross(spin, -r * normal)
    slip_speed = np.linalg.norm(slip, axis=-1, keepdims=True)
    magnitude = np.minimum(friction[:, None] * np.abs(normal_dv)[:, None], slip_speed / SHELL_SLIP_GAIN)
    direction = np.divide(slip, slip_speed, out=np.zeros_like(slip), where=slip_speed > 1e-12)
    dv = -magnitude * direction
    dspin = -(SHELL_SLIP_GAIN - 1.0) / r * np.cross(normal, dv)
    return dv, dspin
