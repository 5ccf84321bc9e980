"""Aiming a stroke's face: which face normal sends the ball to the target with the swing the stroke has,
searched near the clip's own face (a face turned far from it is what the body falls over), and the
rotations that carry the paddle's goal there."""

from __future__ import annotations

import math

import numpy as np

from sim_backend.ballistics.flight import BallState
from sim_backend.wbc.qp import skew
from sim_backend.wbc.track import rotation_vector

__all__ = ["axis_turn", "face_for_stroke", "partial_turn", "planner_faces", "turn_between"]


def axis_turn(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation by `angle` about the unit `axis` (Rodrigues)."""
    k = skew(axis)
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def partial_turn(r: np.ndarray, u: float) -> np.ndarray:
    """The rotation `u` of the way from identity to `r` (about `r`'s own axis)."""
    if u >= 1.0:
        return r
    v = rotation_vector(r) * u
    angle = float(np.linalg.norm(v))
    return np.eye(3) if angle < 1e-9 else axis_turn(v / angle, angle)


def turn_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector `a` onto `b` (Rodrigues)."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    s = float(np.linalg.norm(v))
    if s < 1e-9:
        return np.eye(3) if c > 0 else -np.eye(3)
    k = skew(v / s)
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def planner_faces(planner, at: BallState, target_xy) -> list[tuple[np.ndarray, np.ndarray]]:
    """The racket planner's shots to `target_xy` from `at` (flight times 0.35-1.1 s): (normal, racket
    velocity) pairs, starting points for `face_for_stroke`."""
    plans = []
    for t_flight in np.linspace(0.35, 1.1, 8):
        plan = planner.plan_return(at, tuple(target_xy), (float(t_flight),) * 2, max_ball_speed_mps=30.0)
        if plan is not None:
            plans.append((np.asarray(plan.impact.normal), np.asarray(plan.impact.racket_vel)))
    return plans


def face_for_stroke(planner, at: BallState, swing: np.ndarray, target_xy, toward: np.ndarray,
                    plans: list[tuple[np.ndarray, np.ndarray]], tolerance_m: float = 0.15,
                    turn_cost_m_per_rad: float = 0.3) -> tuple[np.ndarray, float]:  # fmt: skip
    """The face normal (toward the ball) that sends `at` to the target with a racket moving at `swing`,
    and the landing miss. Searched (`planner.face_for_swing`) from the clip's own face `toward`, from it
    tilted 9 and 17 degrees up and down, and from the planner's shots (`plans`) whose racket speed along
    their normal is nearest the swing's; of the faces that land within `tolerance_m` the one nearest the
    clip's wins, else the one with the least miss plus `turn_cost_m_per_rad` x its turn."""
    toward = np.asarray(toward, float)
    near = sorted(plans, key=lambda p: abs(float(np.dot(p[1], p[0])) - float(np.dot(swing, p[0]))))
    side = np.cross(toward, [0.0, 0.0, 1.0])
    side = side / max(float(np.linalg.norm(side)), 1e-9)
    tilted = [axis_turn(side, a) @ toward for a in (0.15, -0.15, 0.3, -0.3)]
    best, best_cost = (toward, math.inf), math.inf
    for n0 in [toward, *tilted, *(n for n, _ in near[:2])]:
        n, miss = planner.face_for_swing(at, tuple(swing), tuple(target_xy), tuple(n0))
        if not math.isfinite(miss):
            continue
        n = np.asarray(n, float)
        turn = math.acos(float(np.clip(abs(n @ toward), -1.0, 1.0)))
        cost = (0.0 if miss <= tolerance_m else miss) + turn_cost_m_per_rad * turn
        if cost < best_cost:
            best, best_cost = (n, miss), cost
        if miss <= tolerance_m and turn < math.radians(15.0):
            break
    return best
