"""Analytic ball control: for an incoming ball, the stroke to play (skill, variation, contact time, the
clip's shift on the floor and its aim), the serve, and the learned residual's context and action.

The racket impact model and the flight predictor score each candidate (see `BallControl`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sim_backend.ballistics import racket
from sim_backend.ballistics.flight import BallState, landing, predict, table_rebound
from sim_backend.ballistics.planner import RacketPlanner
from sim_backend.skill.bundle import Segment, Spec
from sim_backend.skill.catalog import NUM_SKILLS, SKILLS, check_skill
from sim_backend.skill.reference import Placement, Stroke, StrokeLibrary, rot_z
from sim_backend.world.dimensions import GRAVITY_MPS2, TABLE


@dataclass(frozen=True)
class BallControlLimits:
    """Limits of the analytic ball control."""

    max_shift_m: float = 0.6  # how far one stroke may move the player on the floor
    max_shift_speed_mps: float = 2.0  # ... in the time left before the stroke starts
    max_aim_yaw_rad: float = 0.35
    height_weight: float = 4.0  # cost of a metre of contact-height mismatch against a metre of shift
    min_hit_height_m: float = 0.80
    # No contact planned closer than this before the ball's next bounce: a contact at the end of the window
    # (the ball falling past 0.80 m, ~10 ms above the table) played a few ms late is a double bounce
    # (humanoid rallies, seed 11: 3 of the first 4 points lost so, the paddle 3-15 ms after the bounce).
    bounce_margin_s: float = 0.05
    max_late_s: float = 0.3
    max_serve_move_m: float = 0.3
    footwork_min_m: float = 0.15  # side steps for strokes that start further than this to the side
    footwork_overlap_s: float = 0.2  # the step may run this far into the stroke clip's ready phase
    max_footwork_speed: float = 1.8  # footwork clips play at most this much faster than captured


@dataclass
class ReachGoal:
    """The contact a stroke aims at (see `SkillController._face_goal`)."""

    ball: BallState  # at the contact
    target: tuple[float, float]
    normal: np.ndarray  # racket normal toward the ball, re-solved each tick
    swing: np.ndarray  # the reference paddle's velocity at the contact
    face_sign: float  # +1: the forehand face meets the ball

    @staticmethod
    def of(ball: BallState, target, normal, stroke: Stroke, yaw: float) -> ReachGoal:
        """The goal of `stroke` turned to `yaw`: its swing, and which of its faces `normal` is."""
        rot = rot_z(yaw)
        n = np.asarray(normal, float)
        face = 1.0 if np.dot(rot @ stroke.contact_normal, n) > 0 else -1.0
        return ReachGoal(ball, tuple(target), n, rot @ stroke.contact_vel, face)


def far_half_centre(side: int) -> tuple[float, float]:
    """The centre of the half opposite `side`'s (a return's or serve's target when none is given)."""
    return ((1.0 if side == 0 else -1.0) * TABLE.half_length_m / 2, 0.0)


@dataclass(frozen=True)
class StrokeChoice:
    skill: str
    stroke: Stroke
    t_contact_s: float
    ball: BallState
    yaw: float
    shift: np.ndarray
    predicted_landing: tuple[float, float] | None

    def ball_at_contact(self) -> BallState:
        """The chosen ball state carried to the contact time (a residual may have moved the time)."""
        dt = self.t_contact_s - self.ball.t_s
        if abs(dt) <= 1e-6:
            return self.ball
        pos = np.asarray(self.ball.pos) + np.asarray(self.ball.vel) * dt
        return BallState(self.t_contact_s, tuple(pos), self.ball.vel, self.ball.spin)

    def placement(self) -> Placement:
        """The stroke placed so that its contact frame meets the ball (its clip starts `contact_s`
        before the contact; when that is past, the clip starts part-way)."""
        return Placement(self.stroke, self.t_contact_s - self.stroke.contact_s, self.yaw, self.shift)


def _start_move(stroke: Stroke, ball_pos: np.ndarray, rot: np.ndarray, body: np.ndarray) -> float:
    """How far the body must go on the floor to where `stroke` starts, placed to meet `ball_pos`
    (facing `rot`, not yet aimed)."""
    start_root = rot @ stroke.clip.qpos[0, 0:3] + ball_pos - rot @ stroke.contact_pos
    return float(np.hypot(start_root[0] - body[0], start_root[1] - body[1]))


# Serve strokes in the order that worked, in metres of move they are worth: tried first, forehand drive
# serves met the ball late (the paddle 0.26 m behind it at the strike), backhand drives did not.
SERVE_SKILL_COST_M = {
    "backhand_drive": 0.0,
    "backhand_push": 0.05,
    "forehand_push": 0.1,
    "forehand_drive": 0.4,
}


# The learned ball control's input (23) and output (4): see `ball_context` and `apply_residual`.
BALL_CONTEXT = Spec(
    (
        Segment("ball_pos_from_body", 3),
        Segment("ball_vel", 3),
        Segment("ball_spin", 3),
        Segment("target_from_body", 2),
        Segment("skill_one_hot", NUM_SKILLS),
        Segment("stroke_contact_from_body", 3),
        Segment("aim_yaw", 1),
        Segment("lead_s", 1),
        Segment("start_root_from_body", 2),
    )
)
BALL_ACTION = Spec((Segment("contact_offset", 2), Segment("yaw_offset", 1), Segment("time_offset", 1)))
# Full-scale residuals: metres of contact offset, radians of yaw, seconds of timing.
RESIDUAL_SCALE = np.array([0.15, 0.15, 0.2, 0.08])


def ball_context(choice, now_s: float, facing_yaw: float, body_xy: np.ndarray, target_xy) -> np.ndarray:
    """(23,) float32 in the player's frame (x toward the net): what the analytic choice saw and chose."""

    rot = rot_z(facing_yaw)
    ball = choice.ball
    origin = np.array([body_xy[0], body_xy[1], 0.0])
    one_hot = np.zeros(NUM_SKILLS)
    one_hot[SKILLS.index(choice.skill)] = 1.0
    target = np.zeros(2) if target_xy is None else (rot.T @ (np.array([*target_xy, 0.0]) - origin))[0:2]
    contact = rot_z(choice.yaw) @ choice.stroke.contact_pos + choice.shift
    ctx = np.concatenate(
        [
            rot.T @ (np.asarray(ball.pos) - origin),
            rot.T @ np.asarray(ball.vel),
            rot.T @ np.asarray(ball.spin) / 100.0,
            target,
            one_hot,
            rot.T @ (contact - origin),
            [choice.yaw - facing_yaw],
            [choice.t_contact_s - now_s - choice.stroke.contact_s],
            (rot.T @ (rot_z(choice.yaw) @ choice.stroke.clip.qpos[0, 0:3] + choice.shift - origin))[0:2],
        ]
    )
    return ctx.astype(np.float32)


def apply_residual(choice, action: np.ndarray, facing_yaw: float):
    """The choice moved by the learned residual (action in [-1, 1]^4, scaled by RESIDUAL_SCALE)."""
    a = np.clip(np.asarray(action, float), -1.0, 1.0) * RESIDUAL_SCALE
    contact = np.asarray(choice.ball.pos, float) + rot_z(facing_yaw) @ np.array([a[0], a[1], 0.0])
    yaw = choice.yaw + a[2]
    place = Placement.at_contact(choice.stroke, choice.t_contact_s + a[3], contact, yaw)
    return StrokeChoice(choice.skill, choice.stroke, choice.t_contact_s + a[3], choice.ball, yaw, place.shift,
                        choice.predicted_landing)  # fmt: skip


def choose_skill(ball_rel: np.ndarray, lateral_sign: float) -> str:
    """A skill from where the ball is to be struck relative to the pelvis on the floor, in the player's
    frame (x forward, y left; z is the ball's height above the floor).

    `lateral_sign` is +1 for a right-hander (forehand at -y) and -1 for a left-hander.
    """
    forehand = lateral_sign * ball_rel[1] < -0.28
    if ball_rel[2] > 1.30 and forehand:
        return "forehand_smash"
    short = ball_rel[0] > 0.55
    if forehand:
        return "forehand_push" if short else "forehand_drive"
    return "backhand_push" if short else "backhand_drive"


class BallControl:
    """Analytic stroke selection: skill, variation, timing, floor shift and aim for an incoming ball."""

    def __init__(
        self, library: StrokeLibrary, physics, config: BallControlLimits = BallControlLimits()
    ) -> None:
        self.library = library
        self.physics = physics
        self.config = config
        self.planner = RacketPlanner(physics)

    def strikable(self, ball: BallState, player_side: int, bounced: bool) -> list[BallState]:
        """The ball's predicted states after its bounce on `player_side`'s court, before any next bounce.

        `bounced`: that bounce has happened. A serve bounces on the server's court first: the states
        follow the first bounce on this player's court.
        """
        margin = self.config.bounce_margin_s
        if bounced:
            pred = predict(ball, self.physics, duration_s=1.5, max_bounces=1)
            after = (
                pred.states
                if not pred.bounces
                else [s for s in pred.states if s.t_s < pred.bounces[0].state.t_s - margin]
            )
        else:
            pred = predict(ball, self.physics, duration_s=2.5, max_bounces=2)
            mine = next((b for b in pred.bounces if b.side == player_side), None)
            if mine is None or (pred.bounces[0].side != player_side and len(pred.bounces) < 2):
                return []
            b = mine.state
            vel, spin = table_rebound(
                b.vel, b.spin, self.physics.table_restitution, self.physics.table_friction
            )
            post = predict(BallState(b.t_s, b.pos, vel, spin), self.physics, duration_s=1.2, max_bounces=1)
            after = [s for s in post.states if not post.bounces or s.t_s < post.bounces[0].state.t_s - margin]
        return [s for s in after if s.pos[2] >= self.config.min_hit_height_m]

    def choose(
        self,
        states: Sequence[BallState],
        now_s: float,
        facing_yaw: float,
        body_xy: np.ndarray,
        target_xy: tuple[float, float] | None,
        skill: str | None,
        lateral_sign: float = 1.0,
    ) -> StrokeChoice | None:
        """The stroke to play at one of `states`: the one whose placement needs the least move of the
        body (standing at `body_xy`, world) and the least contact-height mismatch, in time to start."""
        cfg = self.config
        rot = rot_z(facing_yaw)
        body = np.array([body_xy[0], body_xy[1], 0.0])
        best = None
        if skill is not None:
            check_skill(skill)
        for s in states:
            b = np.asarray(s.pos)
            rel = rot.T @ (b - body)
            sk = skill or choose_skill(rel, lateral_sign)
            for stroke in self.library.strokes[sk]:
                lead = s.t_s - now_s - stroke.contact_s  # time before the clip must start
                # Late by up to `max_late_s`: the clip starts part-way, skipping some of its ready phase.
                if lead < -cfg.max_late_s:
                    continue
                c = rot @ stroke.contact_pos
                move = _start_move(stroke, b, rot, body)
                if move > cfg.max_shift_m or move > cfg.max_shift_speed_mps * max(
                    lead + stroke.contact_s, 0.0
                ):
                    continue
                cost = cfg.height_weight * abs(b[2] - c[2]) + move + 1.0 * max(-lead, 0.0)
                if best is None or cost < best[0]:
                    best = (cost, sk, stroke, s)
        if best is None:
            return None
        _, sk, stroke, s = best
        yaw, landing_xy = self._aim(stroke, s, facing_yaw, target_xy)
        shift = Placement.at_contact(stroke, s.t_s, np.asarray(s.pos), yaw).shift
        return StrokeChoice(sk, stroke, s.t_s, s, yaw, shift, landing_xy)

    def choose_serve(
        self,
        states: Sequence[BallState],
        now_s: float,
        facing_yaw: float,
        body_xy: np.ndarray,
        side: int,
        target_xy,
    ) -> tuple[StrokeChoice, ReachGoal] | None:
        """A serve and what its reach aims at: of every fourth variation of the four drives and pushes
        and a few contact times, those the server reaches standing (within `max_serve_move_m`), nearest
        first; the first whose reference swing, with some face (`serve_face_for_swing`), makes a legal
        serve: first bounce on `side`'s court, then on the other near `target_xy`."""
        rot = rot_z(facing_yaw)
        body = np.array([body_xy[0], body_xy[1], 0.0])
        if target_xy is None:
            target_xy = far_half_centre(side)
        candidates = []
        for sk in ("backhand_push", "forehand_push", "backhand_drive", "forehand_drive"):
            for stroke in self.library.strokes[sk][::4]:
                for s in states:
                    if s.t_s - now_s - stroke.contact_s < -self.config.max_late_s:
                        continue
                    move = _start_move(stroke, np.asarray(s.pos), rot, body)
                    # The server stands still (the toss is too short a time to step); the reach does the rest.
                    if move <= self.config.max_serve_move_m:
                        candidates.append((move + 0.5 * abs(s.pos[2] - stroke.contact_pos[2]), sk, stroke, s))
        # The two nearest of each skill, nearest first: the swings differ more between skills than within.
        candidates.sort(key=lambda c: c[0])
        tries, taken = [], {}
        for c in candidates:
            if taken.get(c[1], 0) < 2:
                tries.append(c)
                taken[c[1]] = taken.get(c[1], 0) + 1
        guess = None
        for _, sk, stroke, s in tries:
            if guess is None:
                plan = self.planner.plan_serve(s, side, target_xy)
                guess = plan.impact.normal if plan is not None else ((1.0 if side == 0 else -1.0), 0.0, -0.3)
            found = self.planner.serve_face_for_swing(
                s, tuple(rot @ stroke.contact_vel), side, target_xy, guess
            )
            if found is None:
                continue
            shift = Placement.at_contact(stroke, s.t_s, np.asarray(s.pos), facing_yaw).shift
            choice = StrokeChoice(sk, stroke, s.t_s, s, facing_yaw, shift, None)
            return choice, ReachGoal.of(s, found[1], found[0], stroke, facing_yaw)
        return None

    def _impact(self, stroke: Stroke, at: BallState, yaw: float) -> racket.Impact:
        """The ball off the clip's paddle at contact, the clip turned to `yaw` (racket impact model)."""
        rot = rot_z(yaw)
        normal, vel = rot @ stroke.contact_normal, rot @ stroke.contact_vel
        # The face that meets the ball: the forehand normal or its opposite, toward the ball.
        if np.dot(np.asarray(at.vel) - vel, normal) > 0:
            normal = -normal
        return racket.hit(at.vel, at.spin, tuple(normal), tuple(vel), self.physics.paddle_restitution,
                          self.physics.paddle_friction)  # fmt: skip

    def _aim(
        self, stroke: Stroke, at: BallState, facing_yaw: float, target_xy
    ) -> tuple[float, tuple[float, float] | None]:
        """The yaw (about the contact point) whose predicted return lands nearest the target."""
        best = (math.inf, facing_yaw, None)
        for d in np.linspace(-self.config.max_aim_yaw_rad, self.config.max_aim_yaw_rad, 15):
            yaw = facing_yaw + float(d)
            imp = self._impact(stroke, at, yaw)
            land, clearance = landing(BallState(at.t_s, at.pos, imp.vel_out, imp.spin_out), self.physics)
            if land is None:
                continue
            if target_xy is None:
                err = 0.0 if clearance > 0 else 1.0
            else:
                err = math.hypot(land.pos[0] - target_xy[0], land.pos[1] - target_xy[1]) + (
                    2.0 if clearance <= 0 else 0.0
                )
            if err < best[0]:
                best = (err, yaw, (land.pos[0], land.pos[1]))
        return best[1], best[2]


def serve_toss_point(control: BallControl, facing_yaw: float, side: int, body_xy, toss_height_m: float,
                     paddle_pos=None, strike_drop_m: float = 0.16, clear_m: float = 0.11):  # fmt: skip
    """Where to release a serve's toss: where the paddle of a serve stroke played from where the body
    stands (`body_xy`, the pelvis on the floor) meets the ball (`strike_drop_m` above the release,
    falling), kept behind the end line and at least `clear_m` beside the paddle at `paddle_pos` (so the
    rising ball misses it); of the candidates, the one needing the least move whose swing makes a legal
    serve with some face. Returns (release point, (skill, stroke, ReachGoal)), or None when none does."""
    rot = rot_z(facing_yaw)
    sign = -1.0 if side == 0 else 1.0
    behind_x = sign * (TABLE.half_length_m + 0.03)
    fall = -math.sqrt(max(2.0 * GRAVITY_MPS2 * (toss_height_m - strike_drop_m), 0.0))
    # The stroke starts at the release, at most `max_late_s` into its clip (see `BallControl.choose`).
    time_to_strike = math.sqrt(2.0 * toss_height_m / GRAVITY_MPS2) - fall / GRAVITY_MPS2
    late = control.config.max_late_s
    target = far_half_centre(side)
    candidates = []
    for sk in ("forehand_drive", "backhand_drive", "forehand_push", "backhand_push"):
        for stroke in control.library.strokes[sk][::4]:
            if stroke.contact_s - time_to_strike > late - 0.02:
                continue
            start = rot @ stroke.clip.qpos[0, 0:3]
            contact = rot @ stroke.contact_pos - np.array([start[0], start[1], 0.0])
            contact[0:2] += body_xy
            move = max(0.0, sign * (behind_x - contact[0]))  # metres the strike is over the table
            contact[0] = behind_x if move > 0 else contact[0]
            candidates.append((move + SERVE_SKILL_COST_M[sk], move, sk, stroke, contact))
    candidates.sort(key=lambda c: c[0])
    for _, move, sk, stroke, contact in candidates:
        if move > control.config.max_serve_move_m:
            continue
        if (
            paddle_pos is not None
            and math.hypot(contact[0] - paddle_pos[0], contact[1] - paddle_pos[1]) < clear_m
        ):
            continue
        at = BallState(0.0, tuple(contact), (0.0, 0.0, fall), (0.0, 0.0, 0.0))
        swing = tuple(rot @ stroke.contact_vel)
        found = control.planner.serve_face_for_swing(at, swing, side, target, (-sign, 0.0, -0.3))
        if found is not None:
            plan = (sk, stroke, ReachGoal.of(at, found[1], found[0], stroke, facing_yaw))
            return (float(contact[0]), float(contact[1]), float(contact[2] - strike_drop_m)), plan
    return None
