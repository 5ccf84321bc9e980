"""Aiming a stroke's face: which face normal sends the ball to the target with the swing the stroke has,
searched near the clip's own face (a face turned far from it is what the body falls over), and the
rotations that carry the paddle's goal there."""

from __future__ import annotations

import math

import numpy as np

from sim_backend.ballistics.flight import BallState
from sim_backend.ballistics.planner import has_spin
from sim_backend.wbc.qp import skew
from sim_backend.wbc.track import rotation_vector
from sim_backend.world.dimensions import TABLE

__all__ = [
    "axis_turn",
    "face_for_stroke",
    "in_safe_court",
    "landing_xy",
    "partial_turn",
    "planner_faces",
    "turn_between",
]

# Aimed faces must land this far inside the far half's lines (and this + 0.2 m beyond the net).
SAFE_MARGIN_M = 0.15
# Depths (m beyond the net) the face search also aims at, on the target's line, when deeper than it (all
# inside the safe court).
DEEP_AIMS_M = (0.8, 0.95, 1.1)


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


def landing_xy(planner, at: BallState, swing, n, min_clearance_m: float = 0.0) -> tuple[float, float] | None:
    """Where the ball `at`, struck by a racket with normal `n` moving at `swing`, first comes down (None
    when it does not clear the net by the planner's margin, or by `min_clearance_m` where more: a directed
    shot's arc, or never lands)."""
    land, clearance = planner.struck_landing(at, tuple(n), tuple(swing))
    if land is None or clearance <= max(planner.config.min_net_clearance_m, min_clearance_m):
        return None
    return (float(land.pos[0]), float(land.pos[1]))


def in_safe_court(xy, far_sign: float, margin_m: float = SAFE_MARGIN_M) -> bool:
    """Whether `xy` lies on the far half (the side of `far_sign`) at least `margin_m` inside its lines and
    `margin_m` + 0.2 m beyond the net."""
    x = far_sign * xy[0]
    return margin_m + 0.2 <= x <= TABLE.length_m / 2 - margin_m and abs(xy[1]) <= TABLE.width_m / 2 - margin_m


def face_for_stroke(planner, at: BallState, swing: np.ndarray, target_xy, toward: np.ndarray,
                    plans: list[tuple[np.ndarray, np.ndarray]], tolerance_m: float = 0.15,
                    turn_cost_m_per_rad: float = 1.0, max_turn_rad: float = math.pi,
                    min_clearance_m: float = 0.0, spin: str = "") -> tuple[np.ndarray, float]:  # fmt: skip
    """The face normal (toward the ball) that sends `at` to the far half with a racket moving at `swing`,
    as near the target as a face near the clip's own allows, and the landing miss.

    Candidates come from `planner.face_for_swing` aimed at the target from the clip's face `toward`, from
    it tilted 9 and 17 degrees up and down and from the planner's shots (`plans`) whose racket speed along
    their normal is nearest the swing's; and aimed, from the clip's face, at the points of the target's
    line `DEEP_AIMS_M` beyond the net that are deeper than it (a drive's swing sends a ball deep: its face
    would have to turn 60-90 degrees to land it short, and that turn is what the body falls over). Faces landing outside the
    safe court (`in_safe_court`), turned more than `max_turn_rad` from the clip's or (a directed shot's `spin`)
    sending the ball without that spin (`has_spin`) are refused; of the
    rest the least miss beyond `tolerance_m` plus `turn_cost_m_per_rad` x the turn wins. None found: the
    clip's face and an infinite miss."""
    toward = np.asarray(toward, float)
    target = np.asarray(target_xy, float)
    far = 1.0 if target[0] >= 0 else -1.0
    best, best_cost = (toward, math.inf), math.inf

    def evaluate(n: np.ndarray) -> bool:
        """Score the face `n`; True when it is on target with a small turn (the search can stop)."""
        nonlocal best, best_cost
        land = landing_xy(planner, at, swing, n, min_clearance_m)
        if land is None or not in_safe_court(land, far):
            return False
        if spin:
            out = planner.struck(at, tuple(n), tuple(swing))
            if not has_spin(spin, out.vel_out, out.spin_out):
                return False
        miss = float(np.hypot(land[0] - target[0], land[1] - target[1]))
        turn = math.acos(float(np.clip(abs(n @ toward), -1.0, 1.0)))
        if turn > max_turn_rad:
            return False
        cost = (0.0 if miss <= tolerance_m else miss) + turn_cost_m_per_rad * turn
        if cost < best_cost:
            best, best_cost = (n, miss), cost
        return miss <= tolerance_m and turn < math.radians(15.0)

    def consider(n0: np.ndarray, aim_xy) -> bool:
        # Aimed through the net (the flight ignores it), so that a start in the net still has a landing to
        # follow; `evaluate` then refuses what does not clear it.
        n, _ = planner.face_for_swing(at, tuple(swing), tuple(aim_xy), tuple(n0), over_net=False)
        return evaluate(np.asarray(n, float))

    if consider(toward, target):
        return best
    # Deeper aims on the target's line: a drive's swing sends the ball deep, and the face that would land
    # it short is turned 60-90 degrees from the clip's (what the body falls over).
    for x in DEEP_AIMS_M:
        if x > far * target[0]:
            consider(toward, (far * x, target[1]))
    near = sorted(plans, key=lambda p: abs(float(np.dot(p[1], p[0])) - float(np.dot(swing, p[0]))))
    side = np.cross(toward, [0.0, 0.0, 1.0])
    side = side / max(float(np.linalg.norm(side)), 1e-9)
    tilted = [axis_turn(side, a) @ toward for a in (0.15, -0.15, 0.3, -0.3)]
    for n0 in [*tilted, *(n for n, _ in near[:2])]:
        if consider(n0, target):
            break
    return best
