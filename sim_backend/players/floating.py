"""The floating-paddle player: a paddle with no body, moved along a planned stroke trajectory.

Between shots the paddle waits at a ready pose; for a shot it moves (cubic Hermite in position, so
its velocity is continuous) to the start of a straight swing that passes the contact point at the
planned time with the planned velocity and face normal, then recovers to the ready pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim_backend.ballistics.flight import BallState
from sim_backend.ballistics.planner import RacketPlanner, ShotPlan, side_sign
from sim_backend.players.limits import BodyMotion, HumanLimits
from sim_backend.world import quat
from sim_backend.world.dimensions import TABLE

Vec = tuple[float, float, float]
Quat = tuple[float, float, float, float]
SWING_HALF_S = 0.06
RECOVER_S = 0.35


def frame_quat(normal: Vec, forehand: bool, forward: Vec) -> Quat:
    """Paddle orientation (w, x, y, z) whose hitting face points along `normal`, tip as upright as it goes."""
    sign = 1.0 if forehand else -1.0
    length = math.sqrt(sum(c * c for c in normal))
    z = tuple(sign * c / length for c in normal)
    x = (-z[2] * z[0], -z[2] * z[1], 1.0 - z[2] * z[2])  # up minus its component along z
    if math.sqrt(sum(c * c for c in x)) < 1e-6:
        d = sum(f * c for f, c in zip(forward, z, strict=True))
        x = tuple(f - d * c for f, c in zip(forward, z, strict=True))
    n = math.sqrt(sum(c * c for c in x))
    x = tuple(c / n for c in x)
    y = (z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0])
    return quat.from_matrix_columns(x, y, z)


@dataclass
class _Segment:
    """Position by cubic Hermite (continuous velocity), orientation by a smoothstep turn, over [t0, t1]."""

    t0: float
    t1: float
    p0: Vec
    v0: Vec
    p1: Vec
    v1: Vec
    q0: Quat
    q1: Quat

    def __post_init__(self) -> None:
        self.axis, self.angle = quat.relative_axis_angle(self.q0, self.q1)

    def at(self, t: float) -> PaddleCommand:
        d = max(self.t1 - self.t0, 1e-6)
        s = min(max((t - self.t0) / d, 0.0), 1.0)
        s2, s3 = s * s, s * s * s
        h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
        g00, g10, g01, g11 = 6 * s2 - 6 * s, 3 * s2 - 4 * s + 1, -6 * s2 + 6 * s, 3 * s2 - 2 * s
        p0, v0, p1, v1 = self.p0, self.v0, self.p1, self.v1
        pos = tuple(h00 * p0[i] + h10 * d * v0[i] + h01 * p1[i] + h11 * d * v1[i] for i in range(3))
        vel = tuple((g00 * p0[i] + g10 * d * v0[i] + g01 * p1[i] + g11 * d * v1[i]) / d for i in range(3))
        u = s2 * (3 - 2 * s)
        du = 6 * (s - s2) / d
        q = quat.mul(quat.from_axis_angle(self.axis, u * self.angle), self.q0)
        rate = du * self.angle
        return PaddleCommand(pos, q, vel, (self.axis[0] * rate, self.axis[1] * rate, self.axis[2] * rate))


@dataclass(frozen=True)
class PaddleCommand:
    """Paddle pose and velocity for the next block of ball substeps (tuples: this runs every frame)."""

    pos: Vec
    quat: Quat
    vel: Vec
    angvel: Vec


ZERO: Vec = (0.0, 0.0, 0.0)


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _unit(a: Vec) -> Vec:
    n = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    return (a[0] / n, a[1] / n, a[2] / n)


@dataclass
class FloatingPaddlePlayer:
    """One floating paddle: its ready pose, its planned strokes and the command at any time."""

    player: int
    planner: RacketPlanner
    segments: list[_Segment] = field(default_factory=list)
    plan: ShotPlan | None = None
    forehand: bool = True
    rng: np.random.Generator | None = None
    normal_noise_rad: float = 0.0
    speed_noise: float = 0.0
    # Human limits (sim_backend.players.limits): None plays every ball the planner can return.
    limits: HumanLimits | None = None

    def __post_init__(self) -> None:
        self.body = None if self.limits is None else BodyMotion(self.player, self.limits)
        self.react_from = 0.0  # when the ball last started toward this player (the opponent's stroke)
        sign = side_sign(self.player)
        self.forward: Vec = (-sign, 0.0, 0.0)
        self.ready_pos: Vec = (sign * (TABLE.half_length_m + 0.35), 0.0, TABLE.surface_z_m + 0.22)
        self.ready_quat = frame_quat(self.forward, True, self.forward)
        self._cache: tuple[float, PaddleCommand] | None = None

    def reset(self) -> None:
        self.segments = []
        self.plan = None
        self._cache = None
        if self.body is not None:
            self.body.reset()

    def body_state(self, t: float) -> tuple[Vec, Vec]:
        """The body's centre on the floor and its velocity (a player without limits stands at its ready spot)."""
        if self.body is None:
            return (self.ready_pos[0] + side_sign(self.player) * 0.15, 0.0, 0.0), ZERO
        (x, y), (vx, vy) = self.body.state(t)
        return (x, y, 0.0), (vx, vy, 0.0)

    def swinging(self, t: float) -> bool:
        """Whether the paddle is committed to its stroke (too late to re-plan)."""
        return self.plan is not None and t >= self.plan.t_hit_s - SWING_HALF_S - 0.02

    def command(self, t: float) -> PaddleCommand:
        if self._cache is not None and self._cache[0] == t:
            return self._cache[1]
        # Later segments take over from earlier ones (a stroke planned while the last one's recovery runs).
        seg = next((s for s in reversed(self.segments) if s.t0 <= t < s.t1), None)
        done = None if seg is not None else max((s for s in self.segments if s.t1 <= t), key=lambda s: s.t1,
                                                default=None)  # fmt: skip
        if seg is not None:
            cmd = seg.at(t)
        elif done is not None:
            cmd = PaddleCommand(done.p1, done.q1, ZERO, ZERO)
        else:
            cmd = PaddleCommand(self.ready_pos, self.ready_quat, ZERO, ZERO)
        self._cache = (t, cmd)
        return cmd

    def follow(self, plan: ShotPlan, t_now: float, forehand: bool, t_start: float | None = None) -> None:
        """Replace the trajectory with one that plays `plan`, starting from the paddle's state at t_now
        (at `t_start` when later: until then the paddle goes on as it was going).

        The stroke is executed with the player's imprecision: the face tilted by a random angle
        (normal_noise_rad, standard deviation) and the racket speed off by speed_noise (fraction).
        """
        kept = []
        if t_start is not None and t_start > t_now:
            # Until t_start: the segments still running at t_now, and the last one ended (its end pose holds).
            ended = max((s for s in self.segments if s.t1 <= t_now), key=lambda s: s.t1, default=None)
            kept = [s for s in self.segments if s.t0 < t_start and (s.t1 > t_now or s is ended)]
            t_now = t_start
        self._cache = None
        now = self.command(t_now)
        normal, v_r = self._imprecise(plan.impact.normal, plan.impact.racket_vel)
        q_hit = frame_quat(normal, forehand, self.forward)
        p_hit = plan.paddle_pos
        t_hit = plan.t_hit_s
        t_swing = max(t_hit - SWING_HALF_S, t_now + 1e-3)
        lead = t_hit - t_swing
        p_swing = tuple(p_hit[i] - v_r[i] * lead for i in range(3))
        p_end = tuple(p_hit[i] + v_r[i] * SWING_HALF_S for i in range(3))
        t_end = t_hit + SWING_HALF_S
        self.segments = [
            *kept,
            _Segment(t_now, t_swing, now.pos, now.vel, p_swing, v_r, now.quat, q_hit),
            _Segment(t_swing, t_end, p_swing, v_r, p_end, v_r, q_hit, q_hit),
            _Segment(t_end, t_end + RECOVER_S, p_end, v_r, self.ready_pos, ZERO, q_hit, self.ready_quat),
        ]
        self.plan = plan
        self.forehand = forehand
        self._cache = None

    def _imprecise(self, normal: Vec, racket_vel: Vec) -> tuple[Vec, Vec]:
        if self.rng is None or (self.normal_noise_rad == 0 and self.speed_noise == 0):
            return normal, racket_vel
        speed = sum(n * v for n, v in zip(normal, racket_vel, strict=True))
        tilt = self.rng.normal(0.0, self.normal_noise_rad, 2)
        # Two unit vectors perpendicular to the normal span the tilt.
        helper = (1.0, 0.0, 0.0) if abs(normal[0]) < 0.9 else (0.0, 1.0, 0.0)
        a = _unit(_cross(normal, helper))
        b = _cross(normal, a)
        n = _unit(tuple(normal[i] + tilt[0] * a[i] + tilt[1] * b[i] for i in range(3)))
        s = speed * (1.0 + self.rng.normal(0.0, self.speed_noise))
        out = (s * n[0], s * n[1], s * n[2])
        # A brushing stroke (a shot's spin) keeps its brush, along the new face.
        brush = tuple(racket_vel[i] - speed * normal[i] for i in range(3))
        if sum(c * c for c in brush) > 1e-12:
            bn = sum(b * c for b, c in zip(brush, n, strict=True))
            out = tuple(out[i] + brush[i] - bn * n[i] for i in range(3))
        return n, out

    def plan_and_follow(
        self,
        ball: BallState,
        target_xy: tuple[float, float],
        bounced: bool,
        flight_time_range_s: tuple[float, float] | None = None,
        max_ball_speed_mps: float | None = None,
        forehand: bool | None = None,
        min_net_clearance_m: float | None = None,
        spin: str = "",
    ) -> ShotPlan | None:
        """Plan a return of the incoming `ball` to `target_xy` and take it up; None if no stroke can (the ball
        at least `min_net_clearance_m` over the net, when given: a directed shot's arc).

        With limits the body starts toward the ball one reaction time after the ball left the opponent
        (`bounced` False: `ball` is the ball just struck), the contact is the first from the bounce's apex
        on that is within reach of where the body can be by then, and the racket swings no faster than the
        limit; the body walks back to ready after the stroke."""
        limits, body = self.limits, self.body
        reachable = None
        t_start = ball.t_s
        if limits is not None and body is not None:
            if not bounced:
                self.react_from = ball.t_s
            t_start = max(ball.t_s, self.react_from + limits.reaction_s)

            def reachable(s: BallState) -> bool:
                if s.t_s - t_start < limits.swing_s:
                    return False
                return body.reach_point((s.pos[0], s.pos[1]), t_start, s.t_s)[1] <= limits.reach_m

        at_hit = self.planner.hit_point(ball, self.player, bounced=bounced, reachable=reachable)
        if at_hit is None:
            return None
        plan = self.planner.plan_return(
            at_hit,
            target_xy,
            flight_time_range_s,
            max_ball_speed_mps,
            None if limits is None else limits.racket_speed_mps,
            min_net_clearance_m,
            spin,
        )
        if plan is None:
            return None
        if forehand is None:
            # A right-hander's forehand side is their right: -y for player 0, +y for player 1.
            forehand = (at_hit.pos[1] * side_sign(self.player)) >= 0
        self.follow(plan, ball.t_s, forehand, t_start)
        if limits is not None and body is not None:
            goal, _ = body.reach_point((at_hit.pos[0], at_hit.pos[1]), t_start, at_hit.t_s)
            body.go(goal, t_start)
            body.recover(at_hit.t_s + limits.recover_after_s)
        return plan
