"""Analytic racket planner: where and when to hit, and the paddle state that sends the ball to a target.

Used by the floating-paddle player (a paddle with no body), which is the first opponent, the rules'
oracle, a baseline and a teacher. Steps: predict the incoming ball with the simulator's aerodynamics
and table rebound (sim_backend.ballistics.flight); hit it just after the apex of its bounce on our side; choose a
flight time that clears the net; solve the two-point boundary problem for the outgoing velocity by
aiming off the target until the predicted landing (drag and Magnus included) falls on it; invert the
racket impact (sim_backend.ballistics.racket) for the paddle's normal and velocity.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from sim_backend.ballistics.flight import CONTACT_Z_M, Aero, BallState, landing, predict, table_rebound
from sim_backend.ballistics.racket import Impact, hit, solve
from sim_backend.world.dimensions import BALL, GRAVITY_MPS2, NET, PADDLE, TABLE
from sim_backend.world.physics import BallPhysics

Vec = tuple[float, float, float]


# A directed shot's spin: the racket brushes the ball along its face at this speed, upward (topspin),
# downward (backspin) or to the left of the ball's flight (sidespin), as well as pushing it along the
# normal. Friction then spins the ball by at most (1.5 / r) x min(mu x normal impulse, slip / 2.5): about
# 2.4 m/s of tangential change, 180 rad/s (29 rps), at 6 m/s of brush (a drive's median topspin is 49 rps,
# FACTS.md "How people play"; thin: no source for the brush speed itself).
BRUSH_MPS = 6.0
SPIN_AIM_TOLERANCE_M = 0.1  # a brushed flight whose predicted landing misses by more is not taken
SPINS = ("", "top", "back", "side")


def brush_vector(spin: str, v_out: Vec) -> Vec | None:
    """The racket's brush (world, m/s) for a spin class and the wanted outgoing velocity (None: no brush)."""
    if not spin:
        return None
    if spin == "top":
        return (0.0, 0.0, BRUSH_MPS)
    if spin == "back":
        return (0.0, 0.0, -BRUSH_MPS)
    if spin == "side":
        h = math.hypot(v_out[0], v_out[1])
        if h < 1e-9:
            return None
        return (-v_out[1] / h * BRUSH_MPS, v_out[0] / h * BRUSH_MPS, 0.0)  # z x v: to the flight's left
    raise ValueError(f"unknown spin {spin!r}; known: top, back, side (or none)")


def has_spin(spin: str, vel: Vec, ball_spin: Vec, min_rad_s: float = 20.0) -> bool:
    """Whether a ball flying at `vel` with `ball_spin` (rad/s, world) has the spin class `spin` by at least
    `min_rad_s`: topspin, the ball's top turning the way it flies ((spin x up) . flight > 0); backspin, the
    other way; sidespin, about the vertical the way a brush to the flight's left turns it (spin z < 0)."""
    if not spin:
        return True
    h = math.hypot(vel[0], vel[1])
    if spin == "side":
        return ball_spin[2] <= -min_rad_s
    if h < 1e-9:
        return False
    top = (ball_spin[1] * vel[0] - ball_spin[0] * vel[1]) / h  # (spin x z) . flight direction
    if spin == "top":
        return top >= min_rad_s
    if spin == "back":
        return top <= -min_rad_s
    raise ValueError(f"unknown spin {spin!r}; known: top, back, side (or none)")


# A humanoid's serve swings are drives and pushes, fast and flat: they clear the net by less.
SERVE_MIN_NET_CLEARANCE_M = 0.02


@dataclass(frozen=True)
class PlannerConfig:
    """How the analytic planner plays."""

    flight_time_range_s: tuple[float, float] = (0.40, 1.10)
    min_net_clearance_m: float = 0.05
    max_ball_speed_mps: float = 16.0
    hit_after_apex_s: float = 0.03
    min_hit_height_m: float = TABLE.surface_z_m + 0.08
    aim_iterations: int = 6
    aim_tolerance_m: float = 0.01


@dataclass(frozen=True)
class ShotPlan:
    """A planned stroke: the ball state at contact, the impact, and where the ball should land."""

    t_hit_s: float
    ball_at_hit: BallState
    impact: Impact
    target_xy: tuple[float, float]
    predicted_landing_xy: tuple[float, float]
    net_clearance_m: float

    @property
    def paddle_pos(self) -> Vec:
        """Paddle centre at contact: the face touches the ball along the normal."""
        d = BALL.radius_m + PADDLE.blade_half_thickness_m
        p, n = self.ball_at_hit.pos, self.impact.normal
        return (p[0] - d * n[0], p[1] - d * n[1], p[2] - d * n[2])


def _norm(v: Vec) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def side_sign(player: int) -> float:
    """-1 for player 0 (x < 0), +1 for player 1."""
    return -1.0 if player == 0 else 1.0


def ballistic_velocity(p0: Vec, p1: Vec, t_s: float) -> Vec:
    """Vacuum velocity that carries a point from p0 to p1 in t_s."""
    return (
        (p1[0] - p0[0]) / t_s,
        (p1[1] - p0[1]) / t_s,
        (p1[2] - p0[2]) / t_s + 0.5 * GRAVITY_MPS2 * t_s,
    )


def vacuum_net_clearance(p0: Vec, v: Vec) -> float:
    """Ball bottom above the net top where a vacuum parabola from p0 crosses x = 0 (inf if it doesn't)."""
    if v[0] == 0 or p0[0] * v[0] >= 0:
        return math.inf
    t = -p0[0] / v[0]
    z = p0[2] + v[2] * t - 0.5 * GRAVITY_MPS2 * t * t
    return z - BALL.radius_m - (TABLE.surface_z_m + NET.height_m)


class RacketPlanner:
    """Plans returns and serves for one player against the simulator's ball model."""

    def __init__(self, physics: BallPhysics = BallPhysics(), config: PlannerConfig = PlannerConfig()) -> None:
        self.physics = physics
        self.config = config
        self.aero = Aero.from_physics(physics)

    def hit_point(
        self,
        incoming: BallState,
        player: int,
        bounced: bool = False,
        reachable: Callable[[BallState], bool] | None = None,
    ) -> BallState | None:
        """The ball state to strike: just after the apex of its bounce on `player`'s court.

        `bounced`: the ball has already made that bounce. None when it won't bounce there (it is
        going out or into the net) or never rises high enough to hit. `reachable`: a player with limits
        takes the first state from the apex on that it can reach (None when it can reach none).
        """
        pred = predict(incoming, self.physics, duration_s=2.0, max_bounces=1, aero=self.aero)
        if bounced:
            after = (
                pred.states
                if not pred.bounces
                else [s for s in pred.states if s.t_s < pred.bounces[0].state.t_s]
            )
        else:
            if not pred.bounces or pred.bounces[0].side != player:
                return None
            bounce = pred.bounces[0].state
            post = predict(
                BallState(bounce.t_s, bounce.pos, *self._rebound(bounce)),
                self.physics,
                duration_s=1.0,
                max_bounces=1,
                aero=self.aero,
            )
            after = [s for s in post.states if not post.bounces or s.t_s < post.bounces[0].state.t_s]
        if len(after) < 2:
            return None
        apex = max(range(len(after)), key=lambda i: after[i].pos[2])
        t_want = after[apex].t_s + self.config.hit_after_apex_s
        candidates = [s for s in after if s.t_s >= t_want and s.pos[2] >= self.config.min_hit_height_m]
        if reachable is not None:
            return next((s for s in [after[apex], *candidates] if s.pos[2] >= self.config.min_hit_height_m
                         and reachable(s)), None)  # fmt: skip
        if candidates:
            return candidates[0]
        return after[apex] if after[apex].pos[2] >= self.config.min_hit_height_m else None

    def _rebound(self, before: BallState) -> tuple[Vec, Vec]:
        return table_rebound(
            before.vel, before.spin, self.physics.table_restitution, self.physics.table_friction
        )

    def plan_return(
        self,
        at_hit: BallState,
        target_xy: tuple[float, float],
        flight_time_range_s: tuple[float, float] | None = None,
        max_ball_speed_mps: float | None = None,
        max_racket_speed_mps: float | None = None,
        min_net_clearance_m: float | None = None,
        spin: str = "",
    ) -> ShotPlan | None:
        """Plan a stroke at ball state `at_hit` landing on `target_xy`: the fastest flight that clears the net
        (by `min_net_clearance_m` when given, else the config's margin; and that a racket no faster than
        `max_racket_speed_mps` plays, when given), the racket brushing the ball for `spin` (`brush_vector`)."""
        cfg = self.config
        clear = cfg.min_net_clearance_m if min_net_clearance_m is None else max(min_net_clearance_m, 0.0)
        target = (target_xy[0], target_xy[1], CONTACT_Z_M)
        lo, hi = flight_time_range_s or cfg.flight_time_range_s
        max_speed = max_ball_speed_mps or cfg.max_ball_speed_mps
        steps = 15
        for i in range(steps):
            t_flight = lo + (hi - lo) * i / (steps - 1)
            v = ballistic_velocity(at_hit.pos, target, t_flight)
            if math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2) > max_speed:
                continue
            if vacuum_net_clearance(at_hit.pos, v) < clear + 0.03:
                continue
            plan = self._aim(at_hit, target, t_flight, spin)
            if plan is None or plan.net_clearance_m < clear:
                continue
            if max_racket_speed_mps is not None and _norm(plan.impact.racket_vel) > max_racket_speed_mps:
                continue
            if spin and math.dist(plan.predicted_landing_xy, target[0:2]) > SPIN_AIM_TOLERANCE_M:
                continue  # the brushed ball's flight this fast does not land on target (a flat drive's backspin)
            return plan
        if spin:  # no brushed flight lands: the stroke without the brush
            return self.plan_return(at_hit, target_xy, flight_time_range_s, max_ball_speed_mps, max_racket_speed_mps,
                                    min_net_clearance_m)  # fmt: skip
        return None

    def _aim(self, at_hit: BallState, target: Vec, t_flight: float, spin: str = "") -> ShotPlan | None:
        """Shoot for the landing point: move the vacuum aim point until the modelled ball lands on target."""
        cfg = self.config
        aim = target
        impact = None
        land = None
        # A brushed ball's spin bends its flight more (Magnus): twice the corrections.
        for _ in range(cfg.aim_iterations * (2 if spin else 1)):
            v_want = ballistic_velocity(at_hit.pos, aim, t_flight)
            try:
                impact = solve(
                    at_hit.vel,
                    at_hit.spin,
                    v_want,
                    self.physics.paddle_restitution,
                    self.physics.paddle_friction,
                    brush=brush_vector(spin, v_want),
                )
            except ValueError:
                return None
            land, clearance = landing(
                BallState(at_hit.t_s, at_hit.pos, impact.vel_out, impact.spin_out), aero=self.aero
            )
            if land is None:
                return None
            ex, ey = target[0] - land.pos[0], target[1] - land.pos[1]
            if math.hypot(ex, ey) < cfg.aim_tolerance_m:
                break
            aim = (aim[0] + ex, aim[1] + ey, aim[2])
        if impact is None or land is None:
            return None
        return ShotPlan(
            at_hit.t_s, at_hit, impact, (target[0], target[1]), (land.pos[0], land.pos[1]), clearance
        )

    def struck(self, at_hit: BallState, normal: Vec, racket_vel: Vec) -> Impact:
        """The ball's velocity and spin off a racket with `normal` moving at `racket_vel`."""
        return hit(at_hit.vel, at_hit.spin, normal, racket_vel, self.physics.paddle_restitution,
                   self.physics.paddle_friction)  # fmt: skip

    def struck_landing(
        self, at_hit: BallState, normal: Vec, racket_vel: Vec
    ) -> tuple[BallState | None, float]:
        """Where the ball `at_hit`, struck by a racket with `normal` moving at `racket_vel`, first comes down
        to table height (None: never) and its clearance over the net on the way (`landing`)."""
        imp = self.struck(at_hit, normal, racket_vel)
        return landing(BallState(at_hit.t_s, at_hit.pos, imp.vel_out, imp.spin_out), aero=self.aero)

    def face_for_swing(
        self,
        at_hit: BallState,
        racket_vel: Vec,
        target_xy: tuple[float, float],
        normal0: Vec,
        iterations: int = 6,
        over_net: bool = True,
    ) -> tuple[Vec, float]:
        """The racket normal (toward the ball) with which a racket moving at `racket_vel` sends the ball
        `at_hit` to land on `target_xy` (over the net unless `over_net` is False), and the landing miss (m; inf when no normal tried
        clears the net and lands).

        The inverse of `plan_return` for a body whose swing speed is what it is: Gauss-Newton on the
        normal's azimuth and elevation from `normal0`, through the impact model with friction and the
        flight predictor with drag and spin, steps of at most 0.15 rad (the last iteration takes no step,
        so it computes no Jacobian).
        """

        def normal(az: float, el: float) -> Vec:
            return (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))

        def miss(az: float, el: float) -> tuple[float, float] | None:
            land, clearance = self.struck_landing(at_hit, normal(az, el), racket_vel)
            if land is None or (over_net and clearance <= self.config.min_net_clearance_m):
                return None
            return (land.pos[0] - target_xy[0], land.pos[1] - target_xy[1])

        length = math.sqrt(sum(c * c for c in normal0))
        az = math.atan2(normal0[1], normal0[0])
        el = math.asin(max(-1.0, min(1.0, normal0[2] / length)))
        best = (math.inf, az, el)
        h = 1e-3
        for k in range(iterations):
            e = miss(az, el)
            if e is None:
                break
            err = math.hypot(*e)
            if err < best[0]:
                best = (err, az, el)
            if err < self.config.aim_tolerance_m or k == iterations - 1:
                break  # on target, or no iteration left to take the step
            ea, ee = miss(az + h, el), miss(az, el + h)
            if ea is None or ee is None:
                break
            # Newton step on the 2x2 Jacobian of the landing miss in (az, el).
            j11, j21 = (ea[0] - e[0]) / h, (ea[1] - e[1]) / h
            j12, j22 = (ee[0] - e[0]) / h, (ee[1] - e[1]) / h
            det = j11 * j22 - j12 * j21
            if abs(det) < 1e-9:
                break
            da = -(j22 * e[0] - j12 * e[1]) / det
            de = -(-j21 * e[0] + j11 * e[1]) / det
            scale = min(1.0, 0.15 / max(abs(da), abs(de), 1e-12))
            az, el = az + scale * da, el + scale * de
        return normal(best[1], best[2]), best[0]

    def serve_face_for_swing(
        self, at_hit: BallState, racket_vel: Vec, player: int, target_xy: tuple[float, float], normal0: Vec
    ) -> tuple[Vec, tuple[float, float], float] | None:
        """A legal serve with a racket moving at `racket_vel`: the normal (`face_for_swing` aimed at a
        first bounce on the server's court), that first bounce, and the second bounce's miss of
        `target_xy`; None when no first bounce tried gives a legal serve."""
        sign = side_sign(player)
        best = None
        for first in _first_bounces(
            at_hit, player, target_xy, (0.15, 0.22, 0.3, 0.45, 0.6), (0.0, 0.15, 0.3, 0.45)
        ):
            # From the given normal, then from level, closed and open faces toward the net.
            for start in (normal0, (-sign, 0.0, 0.0), (-sign, 0.0, -0.4), (-sign, 0.0, 0.4)):
                n, miss = self.face_for_swing(at_hit, racket_vel, first[0:2], start, over_net=False)
                if miss <= 0.1:
                    break
            if miss > 0.1:
                continue
            imp = hit(at_hit.vel, at_hit.spin, n, racket_vel, self.physics.paddle_restitution,
                      self.physics.paddle_friction)  # fmt: skip
            land = self._serve_landing(at_hit, imp, player, SERVE_MIN_NET_CLEARANCE_M)
            if land is None:
                continue
            err = math.hypot(land[0][0] - target_xy[0], land[0][1] - target_xy[1])
            if best is None or err < best[2]:
                best = (n, first[0:2], err)
        return best

    def _serve_landing(
        self, at_hit: BallState, impact: Impact, player: int, min_clearance_m: float
    ) -> tuple[Vec, float] | None:
        """Where a served ball struck with `impact` bounces on the receiver's court, and its net
        clearance; None unless it bounces on `player`'s court first and clears the net by `min_clearance_m`."""
        pred = predict(BallState(at_hit.t_s, at_hit.pos, impact.vel_out, impact.spin_out), self.physics,
                       duration_s=2.5, max_bounces=2, aero=self.aero)  # fmt: skip
        b = pred.bounces
        if len(b) < 2 or b[0].side != player or b[1].side == player:
            return None
        if pred.net_clearance_m is None or pred.net_clearance_m < min_clearance_m:
            return None
        return b[1].state.pos, pred.net_clearance_m

    def plan_serve(self, at_hit: BallState, player: int, target_xy: tuple[float, float]) -> ShotPlan | None:
        """A serve from `at_hit`: first bounce on the server's court, then land as near `target_xy` as it can."""
        best: tuple[float, ShotPlan] | None = None
        for first in _first_bounces(at_hit, player, target_xy, (0.3, 0.45, 0.6, 0.8), (0.15, 0.3, 0.45)):
            for t1 in (0.07, 0.09, 0.11, 0.14, 0.18, 0.23):
                plan = self._aim(at_hit, first, t1)
                if plan is None:
                    continue
                landed = self._serve_landing(at_hit, plan.impact, player, self.config.min_net_clearance_m)
                if landed is None:
                    continue
                land, clearance = landed
                miss = math.hypot(land[0] - target_xy[0], land[1] - target_xy[1])
                if best is None or miss < best[0]:
                    best = (
                        miss,
                        ShotPlan(at_hit.t_s, at_hit, plan.impact, target_xy, (land[0], land[1]), clearance),
                    )
        return None if best is None else best[1]


def _first_bounces(
    at_hit: BallState, player: int, target_xy: tuple[float, float], depths: tuple, fractions: tuple
) -> list[Vec]:
    """Serve first-bounce points on `player`'s court: `depths` inside its end line, and a fraction of
    the way across from the strike toward the target's side, at table contact height."""
    sign = side_sign(player)
    return [
        (sign * (TABLE.half_length_m - d), at_hit.pos[1] + k * (target_xy[1] - at_hit.pos[1]), CONTACT_Z_M)
        for d in depths
        for k in fractions
    ]
