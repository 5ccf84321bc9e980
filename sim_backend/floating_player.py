"""The floating-paddle player: a paddle with no body, moved along a planned stroke trajectory.

Between shots the paddle waits at a ready pose; for a shot it moves (cubic Hermite in position, so
its velocity is continuous) to the start of a straight swing that passes the contact point at the
planned time with the planned velocity and face normal, then recovers to the ready pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim_backend.dimensions import TABLE
from sim_backend.flight import BallState
from sim_backend.planner import RacketPlanner, ShotPlan, side_sign

Vec = tuple[float, float, float]
SWING_HALF_S = 0.06
RECOVER_S = 0.35


def frame_quat(normal: Vec, forehand: bool, forward: Vec) -> np.ndarray:
    """Paddle orientation (w, x, y, z) whose hitting face points along `normal`, tip as upright as it goes."""
    z = np.asarray(normal, float) * (1.0 if forehand else -1.0)
    z /= np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0])
    x = up - (up @ z) * z
    if np.linalg.norm(x) < 1e-6:
        x = np.asarray(forward, float) - (np.asarray(forward, float) @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return mat_to_quat(np.stack([x, y, z], axis=1))


def mat_to_quat(m: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of a rotation matrix, with w >= 0."""
    t = np.trace(m)
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        q = np.array([0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k]) * 2
        q = np.empty(4)
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def slerp(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    d = float(q0 @ q1)
    if d < 0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + u * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = math.acos(d)
    return (math.sin((1 - u) * theta) * q0 + math.sin(u * theta) * q1) / math.sin(theta)


def angular_velocity(q0: np.ndarray, q1: np.ndarray, dt: float) -> np.ndarray:
    """World angular velocity that turns q0 into q1 in dt."""
    if q0 @ q1 < 0:
        q1 = -q1
    w0, v0 = q0[0], q0[1:]
    w1, v1 = q1[0], q1[1:]
    # q1 * conj(q0)
    dw = w1 * w0 + v1 @ v0
    dv = w0 * v1 - w1 * v0 - np.cross(v1, v0)
    angle = 2 * math.atan2(np.linalg.norm(dv), dw)
    norm = np.linalg.norm(dv)
    return np.zeros(3) if norm < 1e-12 else dv / norm * angle / dt


@dataclass
class _Segment:
    """Position by cubic Hermite, orientation by smoothstep slerp, over [t0, t1]."""

    t0: float
    t1: float
    p0: np.ndarray
    v0: np.ndarray
    p1: np.ndarray
    v1: np.ndarray
    q0: np.ndarray
    q1: np.ndarray

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = max(self.t1 - self.t0, 1e-6)
        s = min(max((t - self.t0) / d, 0.0), 1.0)
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        g00, g10, g01, g11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
        pos = h00 * self.p0 + h10 * d * self.v0 + h01 * self.p1 + h11 * d * self.v1
        vel = (g00 * self.p0 + g10 * d * self.v0 + g01 * self.p1 + g11 * d * self.v1) / d
        u = s * s * (3 - 2 * s)
        return pos, vel, slerp(self.q0, self.q1, u)


@dataclass
class PaddleCommand:
    """Paddle pose and velocity for the next block of ball substeps."""

    pos: np.ndarray
    quat: np.ndarray
    vel: np.ndarray
    angvel: np.ndarray


@dataclass
class FloatingPaddlePlayer:
    """One floating paddle: its ready pose, its planned strokes and the command at any time."""

    player: int
    planner: RacketPlanner
    segments: list[_Segment] = field(default_factory=list)
    plan: ShotPlan | None = None
    forehand: bool = True

    def __post_init__(self) -> None:
        sign = side_sign(self.player)
        self.forward = np.array([-sign, 0.0, 0.0])
        self.ready_pos = np.array([sign * (TABLE.half_length_m + 0.35), 0.0, TABLE.surface_z_m + 0.22])
        self.ready_quat = frame_quat(tuple(self.forward), True, tuple(self.forward))

    def reset(self) -> None:
        self.segments = []
        self.plan = None

    def swinging(self, t: float) -> bool:
        """Whether the paddle is committed to its stroke (too late to re-plan)."""
        return self.plan is not None and t >= self.plan.t_hit_s - SWING_HALF_S - 0.02

    def command(self, t: float) -> PaddleCommand:
        seg = next((s for s in self.segments if s.t0 <= t < s.t1), None)
        if seg is None:
            last = self.segments[-1] if self.segments and t >= self.segments[-1].t1 else None
            pos = last.p1 if last is not None else self.ready_pos
            quat = last.q1 if last is not None else self.ready_quat
            return PaddleCommand(pos.copy(), quat.copy(), np.zeros(3), np.zeros(3))
        pos, vel, quat = seg.at(t)
        dt = 1e-3
        _, _, q2 = seg.at(min(t + dt, seg.t1))
        w = angular_velocity(quat, q2, dt) if t + dt <= seg.t1 else np.zeros(3)
        return PaddleCommand(pos, quat, vel, w)

    def follow(self, plan: ShotPlan, t_now: float, forehand: bool) -> None:
        """Replace the trajectory with one that plays `plan`, starting from the paddle's state at t_now."""
        now = self.command(t_now)
        n = np.asarray(plan.impact.normal)
        v_r = np.asarray(plan.impact.racket_vel)
        q_hit = frame_quat(tuple(n), forehand, tuple(self.forward))
        p_hit = np.asarray(plan.paddle_pos)
        t_hit = plan.t_hit_s
        t_swing = max(t_hit - SWING_HALF_S, t_now + 1e-3)
        p_swing = p_hit - v_r * (t_hit - t_swing)
        t_end = t_hit + SWING_HALF_S
        self.segments = [
            _Segment(t_now, t_swing, now.pos, now.vel, p_swing, v_r, now.quat, q_hit),
            _Segment(t_swing, t_end, p_swing, v_r, p_hit + v_r * SWING_HALF_S, v_r, q_hit, q_hit),
            _Segment(
                t_end,
                t_end + RECOVER_S,
                p_hit + v_r * SWING_HALF_S,
                v_r,
                self.ready_pos,
                np.zeros(3),
                q_hit,
                self.ready_quat,
            ),
        ]
        self.plan = plan
        self.forehand = forehand

    def plan_and_follow(
        self,
        ball: BallState,
        target_xy: tuple[float, float],
        bounced: bool,
        flight_time_range_s: tuple[float, float] | None = None,
        max_ball_speed_mps: float | None = None,
        forehand: bool | None = None,
    ) -> ShotPlan | None:
        """Plan a return of the incoming `ball` to `target_xy` and take it up; None if no stroke can."""
        at_hit = self.planner.hit_point(ball, self.player, bounced=bounced)
        if at_hit is None:
            return None
        plan = self.planner.plan_return(at_hit, target_xy, flight_time_range_s, max_ball_speed_mps)
        if plan is None:
            return None
        if forehand is None:
            # A right-hander's forehand side is their right: -y for player 0, +y for player 1.
            forehand = (at_hit.pos[1] * side_sign(self.player)) >= 0
        self.follow(plan, ball.t_s, forehand)
        return plan
