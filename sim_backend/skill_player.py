"""Humanoids that play strokes: a learned tracking policy follows a reference built from the stroke library.

The skill level's runtime (docs/training.md, "Runtime"). Per incoming ball the player's ball control
picks a stroke: the skill (the shot's, or forehand/backhand, drive/push/smash from where the ball
will be), one of the skill's reference variations, the time of contact, a shift of the whole clip on
the floor so that the clip's paddle meets the predicted ball, and a yaw that aims the return at the
shot's target (the racket impact model and the flight predictor score each candidate). The clip,
shifted and rotated, becomes the reference; the tracking policy pi(a | s, z) of the bundle turns it
into PD targets at 30 Hz (sim_backend.tracking), exactly as in training (training/envs/imitation.py).
Between strokes the player holds the last frame of the previous one.

Everything here is numpy and MuJoCo: the Blender add-on runs it without torch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np

from sim_backend import quat, racket
from sim_backend.bundle import BundleError, Policy, Segment, Spec, load_bundle
from sim_backend.dimensions import BALL, GRAVITY_MPS2, PADDLE, TABLE
from sim_backend.flight import BallState, landing, predict, table_rebound
from sim_backend.humanoid import mirror_action_map
from sim_backend.planner import RacketPlanner
from sim_backend.reach import Reach, ReachConfig
from sim_backend.reference import (
    REPO,
    TRACKER_OBS,
    Placement,
    Reference,
    Stroke,
    StrokeLibrary,
    footwork_before,
    rot_z,
    tracker_observation,
)
from sim_backend.skills import check_skill
from sim_backend.tracking import TrackingLaw

DEFAULT_CONTROLLER = REPO / "presets" / "controllers" / "tracker.npz"
DEFAULT_BALL_CONTROL = REPO / "presets" / "controllers" / "ball_control.npz"
DEFAULT_MIXER = REPO / "presets" / "controllers" / "mixer.npz"


@dataclass(frozen=True)
class BallControlConfig:
    """Limits of the analytic ball control."""

    max_shift_m: float = 0.6  # how far one stroke may move the player on the floor
    max_shift_speed_mps: float = 2.0  # ... in the time left before the stroke starts
    max_aim_yaw_rad: float = 0.35
    height_weight: float = 4.0  # cost of a metre of contact-height mismatch against a metre of shift
    min_hit_height_m: float = 0.80
    max_late_s: float = 0.3
    max_serve_move_m: float = 0.3
    footwork_min_m: float = 0.15  # side steps for strokes that start further than this to the side
    footwork_overlap_s: float = 0.2  # the step may run this far into the stroke clip's ready phase
    max_footwork_speed: float = 1.8  # footwork clips play at most this much faster than captured


@dataclass(frozen=True)
class FaceLoopConfig:
    """The face, closed at the body's rate just before a contact (see `SkillController._steer_face`)."""

    window_s: float = 0.1  # from this long before the planned contact
    release_s: float = 0.05  # ... to this long after it
    gain: float = 3.0  # wrist targets: the last tick's plus this many times the measured wrist turn
    max_rad: float = 1.2  # per wrist joint
    hold_weight: float = 1.0  # metres of the paddle centre's move per radian of face turn (in the solve)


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
        Segment("skill_one_hot", 5),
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
    from sim_backend.skills import SKILLS

    rot = rot_z(facing_yaw)
    ball = choice.ball
    origin = np.array([body_xy[0], body_xy[1], 0.0])
    one_hot = np.zeros(5)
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
        self, library: StrokeLibrary, physics, config: BallControlConfig = BallControlConfig()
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
        if bounced:
            pred = predict(ball, self.physics, duration_s=1.5, max_bounces=1)
            after = (
                pred.states
                if not pred.bounces
                else [s for s in pred.states if s.t_s < pred.bounces[0].state.t_s]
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
            after = [s for s in post.states if not post.bounces or s.t_s < post.bounces[0].state.t_s]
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


# The mixer (the paper's Eq. 8): PD targets a = phi * a_u + (1 - phi) * a_skill, joint by joint, where a_u
# tracks the universal stroke (the best for the ball of any skill) and a_skill the commanded skill's.
# phi is per joint group and follows a sigmoid in time around the contact, whose level and slope the
# mixer picks per ball (see `blend_weights`).
MIXER_GROUPS = ("legs", "torso", "shoulder", "elbow", "wrist")
MIXER_CONTEXT = Spec(
    (
        *BALL_CONTEXT.segments,
        Segment("universal_skill_one_hot", 5),
        Segment("universal_contact_from_body", 3),
        Segment("universal_lead_s", 1),
    )
)
MIXER_ACTION = Spec((Segment("blend_level", len(MIXER_GROUPS)), Segment("blend_slope", len(MIXER_GROUPS))))
MIXER_TIME_SCALE_S = 0.3


def mixer_groups(config) -> np.ndarray:
    """(31,) the MIXER_GROUPS index of each hinge: the playing arm's shoulder, elbow and wrist; the
    legs; everything else (abdomen, neck, free arm) is the torso."""
    from sim_backend.humanoid import joint_names

    hand = config.handedness
    out = []
    for n in joint_names(config):
        if n.startswith(f"{hand}_shoulder"):
            out.append(2)
        elif n.startswith(f"{hand}_elbow"):
            out.append(3)
        elif n.startswith(f"{hand}_wrist"):
            out.append(4)
        elif "hip" in n or "knee" in n or "ankle" in n:
            out.append(0)
        else:
            out.append(1)
    return np.array(out)


def blend_weights(action: np.ndarray, t_from_contact_s: float) -> np.ndarray:
    """(5,) phi per joint group at `t_from_contact_s` from the contact (phi = 1: all universal):
    sigmoid(4 level - 2 + 4 slope t / 0.3 s), level and slope the mixer's action clipped to [-1, 1].
    A zero action gives phi = 0.12 throughout: mostly the commanded skill."""
    a = np.clip(np.asarray(action, float), -1.0, 1.0)
    k = len(MIXER_GROUPS)
    return 1.0 / (1.0 + np.exp(-(4.0 * a[:k] - 2.0 + 4.0 * a[k:] * t_from_contact_s / MIXER_TIME_SCALE_S)))


def mixer_context(
    skill_choice, universal_choice, now_s: float, facing_yaw: float, body_xy, target_xy
) -> np.ndarray:
    """(32,) float32: the skill stroke's ball context and what the universal stroke chose instead."""
    from sim_backend.skills import SKILLS

    rot = rot_z(facing_yaw)
    one_hot = np.zeros(5)
    one_hot[SKILLS.index(universal_choice.skill)] = 1.0
    contact = rot_z(universal_choice.yaw) @ universal_choice.stroke.contact_pos + universal_choice.shift
    origin = np.array([body_xy[0], body_xy[1], 0.0])
    extra = np.concatenate(
        [
            one_hot,
            rot.T @ (contact - origin),
            [universal_choice.t_contact_s - now_s - universal_choice.stroke.contact_s],
        ]
    )
    ctx = ball_context(skill_choice, now_s, facing_yaw, body_xy, target_xy)
    return np.concatenate([ctx, extra]).astype(np.float32)


class Track:
    """One reference the tracker follows: the stroke it plays, and that stroke's reach."""

    def __init__(self, reach: Reach | None) -> None:
        self.reference: Reference | None = None
        self.choice: StrokeChoice | None = None
        self.goal: ReachGoal | None = None
        self.reach = reach


class SkillController:
    """One humanoid's controller: tracking policy + reference + ball control; writes its actuators at 30 Hz.

    `skills`: "commanded" plays each shot's skill (the default); "universal" plays whichever stroke of
    any skill suits the ball (the ASE-style baseline: one universal policy with a task policy on top).
    `transition`: "blend" blends one reference into the next over at least 0.25 s; "explicit" switches
    at once (the ET baseline). With a `mixer` (anything with act((1, 32)) -> (1, 10)) the controller
    tracks both the commanded and the universal stroke and blends their PD targets joint by joint.
    """

    def __init__(
        self,
        policy: Policy,
        library: StrokeLibrary,
        physics,
        side: int,
        player_index,
        facing_yaw: float,
        reach: ReachConfig | None = ReachConfig(),
        skills: str = "commanded",
        transition: str = "blend",
        mixer=None,
        face_loop: FaceLoopConfig | None = FaceLoopConfig(),
    ) -> None:
        if skills not in ("commanded", "universal"):
            raise ValueError(f"skills must be 'commanded' or 'universal', got {skills!r}")
        if transition not in ("blend", "explicit"):
            raise ValueError(f"transition must be 'blend' or 'explicit', got {transition!r}")
        self.latent_size = max(policy.obs_spec.size - TRACKER_OBS.size, 0)
        expected = (
            Spec((*TRACKER_OBS.segments, Segment("latent", self.latent_size)))
            if self.latent_size
            else TRACKER_OBS
        )
        policy.check_observation(expected, who="the humanoid tracking player")
        if mixer is not None and hasattr(mixer, "check_observation"):
            mixer.check_observation(MIXER_CONTEXT, who="the mixer")
        self.policy = policy
        self.latent = np.zeros(self.latent_size, np.float32)
        if self.latent_size:
            self.latent[0] = 1.0
        self.library = library
        self.side = side
        self.p = player_index
        self.facing_yaw = facing_yaw
        self.lateral_sign = -1.0 if library.config.handedness == "left" else 1.0
        # (to the right-hander's order, back to this player's): see `observe`.
        self.mirror = None
        if library.config.handedness == "left":
            self.mirror = (mirror_action_map(library.config.mirrored()), mirror_action_map(library.config))
        self.control = BallControl(library, physics)
        self.control_dt_s = 1.0 / policy.control_hz
        scale = float(policy.manifest.get("action_scale_rad", 0.5))
        self.law = TrackingLaw(
            library.config, scale, bool(policy.manifest.get("velocity_feedforward", False))
        )
        self.skills = skills
        self.blend = (0.25, 1.0) if transition == "blend" else (1e-3, 1e6)  # (min blend s, move speed m/s)
        self.next_control_s = 0.0
        # The learned ball control: anything with act((1, 23)) -> (1, 4) (a bundle, or a trainer's sampler).
        self.ball_policy = None
        self.mixer = mixer
        self.mix_action = np.zeros(MIXER_ACTION.size)
        self.phi = np.zeros(len(MIXER_GROUPS))  # the blend weights of the last tick
        self.groups = mixer_groups(library.config)
        self.body_xy: np.ndarray | None = None  # the pelvis on the floor at the last tick (world)
        n_tracks = 2 if mixer is not None else 1
        self.tracks = [
            Track(Reach(library.config, reach) if reach is not None else None) for _ in range(n_tracks)
        ]
        self.planner = self.control.planner
        self.last_ref_hinges: np.ndarray | None = None
        self.serve_plan: tuple[str, Stroke, ReachGoal] | None = None  # chosen with the toss
        self.face_loop = face_loop if reach is not None else None
        self.wrist = self.tracks[0].reach.wrist if self.face_loop else np.zeros(0, int)
        self.wrist_ids = self.p.actuator_ids[self.wrist]
        self.face_offset = np.zeros(len(self.wrist))  # the face loop's turn of the wrist targets (rad)
        self.wrist_base = np.zeros(len(self.wrist))  # the wrist targets of the last tick
        self.serving = False

    # The commanded skill's track is the controller's reference and choice.
    @property
    def reference(self) -> Reference | None:
        return self.tracks[0].reference

    @reference.setter
    def reference(self, value: Reference) -> None:
        self.tracks[0].reference = value

    @property
    def choice(self) -> StrokeChoice | None:
        return self.tracks[0].choice

    def _ready_segment(self, t_s: float, shift: np.ndarray) -> Placement:
        ready = self.library.ready
        # The ready clip ends where it starts: hold its first frame from `t_s` on.
        last = ready.clip.n_frames
        return Placement(ready, t_s - last / ready.clip.fps, self.facing_yaw, shift)

    def reset(self, t_s: float, data: mujoco.MjData) -> None:
        """Back to the ready stance where the body now stands (between points)."""
        root = data.qpos[self.p.root_qpos][0:3]
        nominal = rot_z(self.facing_yaw) @ self.library.ready.clip.qpos[0, 0:3]
        shift = np.array([root[0] - nominal[0], root[1] - nominal[1], 0.0])
        for tr in self.tracks:
            tr.reference = Reference(self._ready_segment(t_s, shift.copy()), *self.blend)
            tr.choice = tr.goal = None
            if tr.reach is not None:
                tr.reach.reset()
        self.last_ref_hinges = None
        self.body_xy = root[0:2].copy()
        self.next_control_s = t_s

    def plan(self, ball: BallState, bounced: bool, target_xy, skill: str | None, now_s: float) -> bool:
        states = self.control.strikable(ball, self.side, bounced)
        return self._schedule(states, now_s, target_xy, skill)

    def _choose(self, states, now_s: float, body, target_xy, skill: str | None) -> StrokeChoice | None:
        choice = self.control.choose(
            states, now_s, self.facing_yaw, body, target_xy, skill, self.lateral_sign
        )
        if choice is None and skill is not None:
            # The asked skill reaches nowhere near the ball: play whichever does (the shot's target stays).
            choice = self.control.choose(
                states, now_s, self.facing_yaw, body, target_xy, None, self.lateral_sign
            )
        return choice

    def _schedule(self, states, now_s: float, target_xy, skill: str | None) -> bool:
        body = self.body_xy if self.body_xy is not None else self.reference.sample(now_s)[0][0:2]
        for tr in self.tracks:
            ref = tr.reference
            ref.cancel_pending(now_s)
            cur = ref.current
            settled = ref.previous is None or now_s >= ref.blend_start_s + ref.blend_s
            if settled and now_s >= cur.t0_s + cur.stroke.clip.duration_s:
                # Holding after a stroke: the held pose moves to where the body stands, so the next
                # blend starts from the body rather than from where the last reference left it.
                drift = body - ref.sample(now_s)[0][0:2]
                cur.shift = cur.shift + np.array([drift[0], drift[1], 0.0])
        choice = self._choose(states, now_s, body, target_xy, None if self.skills == "universal" else skill)
        if choice is None:
            return False
        self.serving = False
        if self.ball_policy is not None:
            ctx = ball_context(choice, now_s, self.facing_yaw, body, target_xy)
            choice = apply_residual(choice, self.ball_policy.act(ctx[None])[0], self.facing_yaw)
        choices = [choice]
        if len(self.tracks) > 1:
            universal = self._choose(states, now_s, body, target_xy, None) or choice
            choices.append(universal)
            ctx = mixer_context(choice, universal, now_s, self.facing_yaw, body, target_xy)
            self.mix_action = np.asarray(self.mixer.act(ctx[None])[0], float)
        for tr, ch in zip(self.tracks, choices, strict=True):
            self._play(tr, ch, self._face_goal(ch, target_xy), body, now_s)
        return True

    def _play(self, tr: Track, choice: StrokeChoice, goal: ReachGoal | None, body, now_s: float) -> None:
        tr.choice, tr.goal = choice, goal
        seg = choice.placement()
        footwork = self._footwork(tr.reference, seg, body, now_s)
        if footwork is not None:
            tr.reference.play(footwork, now_s=now_s)
            tr.reference.play(seg)
        else:
            tr.reference.play(seg, now_s=now_s)

    def _face_goal(self, choice: StrokeChoice, target_xy) -> ReachGoal | None:
        """What the reach aims at for `choice`: the ball at the contact, the return's target (the
        opponent's half's centre when None), and a first racket normal: that of the racket planner's
        shot (flight times 0.35-1.1 s) whose racket speed along the normal is nearest the stroke's
        reference swing. None when no shot reaches the target."""
        if target_xy is None:
            target_xy = far_half_centre(self.side)
        at = choice.ball_at_contact()
        swing = rot_z(choice.yaw) @ choice.stroke.contact_vel
        best = None
        for t_flight in np.linspace(0.35, 1.1, 10):
            plan = self.planner.plan_return(at, target_xy, (float(t_flight),) * 2, max_ball_speed_mps=30.0)
            if plan is None:
                continue
            n = np.asarray(plan.impact.normal)
            cost = abs(float(np.dot(plan.impact.racket_vel, n)) - float(np.dot(swing, n)))
            if best is None or cost < best[0]:
                best = (cost, n)
        return None if best is None else ReachGoal.of(at, target_xy, best[1], choice.stroke, choice.yaw)

    def _reach_target(self, tr: Track) -> tuple[np.ndarray, np.ndarray | None]:
        """The paddle centre and forehand-face normal the reach aims at: the face that sends the ball to
        the target with the reference's swing velocity (re-solved from the last tick's face), or, with no
        goal, the ball's centre and the reference's own face."""
        ch, g = tr.choice, tr.goal
        if g is None:
            return np.asarray(ch.ball_at_contact().pos), None
        n, _ = self.planner.face_for_swing(g.ball, tuple(g.swing), g.target, tuple(g.normal))
        g.normal = np.asarray(n)
        d = BALL.radius_m + PADDLE.blade_half_thickness_m
        return np.asarray(g.ball.pos) - d * g.normal, g.face_sign * g.normal

    def _footwork(self, ref: Reference, seg: Placement, body: np.ndarray, now_s: float) -> Placement | None:
        """A side step before `seg` when it starts far to the side of the body (`footwork_before`)."""
        cfg = self.control.config
        return footwork_before(
            self.library.footwork, ref, seg, body, now_s, self.facing_yaw,
            cfg.footwork_min_m, cfg.footwork_overlap_s, cfg.max_footwork_speed,
        )  # fmt: skip

    def serve_toss(
        self, toss_height_m: float, paddle_pos=None, strike_drop_m: float = 0.16, clear_m: float = 0.11
    ) -> tuple[float, float, float] | None:
        """Where to release a serve's toss: where the paddle of a serve stroke played from where the
        body stands meets the ball (`strike_drop_m` above the release, falling), kept behind the end
        line and at least `clear_m` beside the paddle at `paddle_pos` (so the rising ball misses it); of
        the candidates, the one needing the least move whose swing makes a legal serve with some face.
        None when none does."""
        rot = rot_z(self.facing_yaw)
        body = (
            self.body_xy if self.body_xy is not None else self.reference.sample(self.next_control_s)[0][0:2]
        )
        sign = -1.0 if self.side == 0 else 1.0
        behind_x = sign * (TABLE.half_length_m + 0.03)
        fall = -math.sqrt(max(2.0 * GRAVITY_MPS2 * (toss_height_m - strike_drop_m), 0.0))
        # The stroke starts at the release, at most `max_late_s` into its clip (see `BallControl.choose`).
        time_to_strike = math.sqrt(2.0 * toss_height_m / GRAVITY_MPS2) - fall / GRAVITY_MPS2
        late = self.control.config.max_late_s
        target = far_half_centre(self.side)
        candidates = []
        for sk in ("forehand_drive", "backhand_drive", "forehand_push", "backhand_push"):
            for stroke in self.library.strokes[sk][::4]:
                if stroke.contact_s - time_to_strike > late - 0.02:
                    continue
                start = rot @ stroke.clip.qpos[0, 0:3]
                contact = rot @ stroke.contact_pos - np.array([start[0], start[1], 0.0])
                contact[0:2] += body
                move = max(0.0, sign * (behind_x - contact[0]))  # metres the strike is over the table
                contact[0] = behind_x if move > 0 else contact[0]
                candidates.append((move + SERVE_SKILL_COST_M[sk], move, sk, stroke, contact))
        candidates.sort(key=lambda c: c[0])
        self.serve_plan = None
        for _, move, sk, stroke, contact in candidates:
            if move > self.control.config.max_serve_move_m:
                continue
            if (
                paddle_pos is not None
                and math.hypot(contact[0] - paddle_pos[0], contact[1] - paddle_pos[1]) < clear_m
            ):
                continue
            at = BallState(0.0, tuple(contact), (0.0, 0.0, fall), (0.0, 0.0, 0.0))
            swing = tuple(rot @ stroke.contact_vel)
            found = self.planner.serve_face_for_swing(at, swing, self.side, target, (-sign, 0.0, -0.3))
            if found is not None:
                self.serve_plan = (sk, stroke, ReachGoal.of(at, found[1], found[0], stroke, self.facing_yaw))
                return float(contact[0]), float(contact[1]), float(contact[2] - strike_drop_m)
        return None

    def plan_serve(self, strike: BallState, target_xy) -> bool:
        """Strike the tossed ball on its way down so that it bounces on the own court, then on the
        opponent's near `target_xy` (a legal serve): the stroke, contact time and aim are searched
        with the racket model and the flight predictor."""
        now = max(self.next_control_s - self.control_dt_s, 0.0)
        body = self.body_xy if self.body_xy is not None else self.reference.sample(now)[0][0:2]
        pred = predict(strike, self.control.physics, duration_s=0.12, max_bounces=0)
        found = self.control.choose_serve(pred.states[::3], now, self.facing_yaw, body, self.side, target_xy)
        if found is None and self.serve_plan is not None:
            # The serve found when choosing the toss (aimed at the far half's centre).
            sk, stroke, goal = self.serve_plan
            s = min(pred.states, key=lambda st: abs(st.pos[2] - goal.ball.pos[2]))
            shift = Placement.at_contact(stroke, s.t_s, np.asarray(s.pos), self.facing_yaw).shift
            goal = replace(goal, ball=s)
            found = (StrokeChoice(sk, stroke, s.t_s, s, self.facing_yaw, shift, None), goal)
        self.serve_plan = None
        if found is None:
            return False
        self.serving = True
        for tr in self.tracks:  # (both tracks serve alike)
            tr.reference.cancel_pending(now)
            tr.choice, tr.goal = found[0], replace(found[1])
            tr.reference.play(found[0].placement(), now_s=now)
        return True

    def observe(
        self, t_s: float, data: mujoco.MjData, paddle, track: Track | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The policy's input (observation and latent) and the reference (qpos, qvel) of the next tick,
        for `track` (the commanded skill's by default).

        The tracker was trained on a right-handed body: a left-hander's state and reference are
        mirrored in the x-z plane into a right-hander's before the policy sees them (`act` mirrors its
        output back), so one policy plays both hands.
        """
        tr = track or self.tracks[0]
        p = self.p
        t_next = t_s + self.control_dt_s
        ref_q, ref_v, phase = tr.reference.sample(t_next)
        if tr.reach is not None and tr.choice is not None:
            tc = tr.choice.t_contact_s
            w = tr.reach.weight(t_next, tc)
            if w > 0.0:
                dw = (tr.reach.weight(t_next + 1e-3, tc) - w) / 1e-3
                ref_q[7:] = tr.reach.applied(ref_q[7:], w)
                ref_v[6:] += dw * tr.reach.offset
        state = [
            data.qpos[p.root_qpos][None].copy(), data.qvel[p.root_qvel][None].copy(),
            data.qpos[p.joint_qpos][None].copy(), data.qvel[p.joint_qvel][None].copy(),
            np.asarray(paddle.pos, float)[None], np.asarray(paddle.quat, float)[None],
            np.asarray(paddle.vel, float)[None], ref_q[None].copy(),
        ]  # fmt: skip
        if self.mirror is not None:
            state = _mirror_state(state, *self.mirror[0])
        obs = tracker_observation(*state, np.array([phase]))
        return np.concatenate([obs[0], self.latent]), ref_q, ref_v

    def act(self, t_s: float, data: mujoco.MjData, paddle) -> bool:
        """At each control tick, set this player's PD targets; True when it acted. Between ticks (at
        every body step) the face loop may turn the wrist targets."""
        acted = self._tick(t_s, data, paddle)
        if self.face_loop is not None:
            if acted:
                self.wrist_base = data.ctrl[self.wrist_ids].copy()
            self._steer_face(t_s, data, paddle)
        return acted

    def _steer_face(self, t_s: float, data: mujoco.MjData, paddle) -> None:
        """In the last moments before a planned contact, turn the wrist toward the face that sends the
        ball to the target with the racket velocity the body actually has (measured at every body
        step; `RacketPlanner.face_for_swing`): the wrist targets become the last tick's plus `gain`
        times the wrist turn (damped least squares, the paddle centre held) from the present face to
        that one.

        The tracked swing meets the ball 7-15 degrees off the aimed face, with a racket velocity
        25-30 degrees off the reference's; had the face been the one re-solved for the actual racket
        velocity, 2-5 times as many touched balls would have been returned (docs/training.md,
        "Fourth session"). The 30 Hz tracker cannot correct that; this loop runs at 240 Hz."""
        cfg, tr = self.face_loop, self.tracks[0]
        if len(self.tracks) > 1 and self.phi[MIXER_GROUPS.index("wrist")] > 0.5:
            tr = self.tracks[1]  # the mixer gives the wrist to the universal stroke
        ch, g = tr.choice, tr.goal
        active = ch is not None and g is not None and not self.serving
        if active:
            dt = ch.t_contact_s - t_s
            active = -cfg.release_s <= dt <= cfg.window_s
        if not active:
            if np.any(self.face_offset):
                self.face_offset[:] = 0.0
                data.ctrl[self.wrist_ids] = self.wrist_base
            return
        n, _ = self.planner.face_for_swing(g.ball, tuple(paddle.vel), g.target, tuple(g.normal), iterations=3)
        want = g.face_sign * np.asarray(n)
        have = np.asarray(quat.rotate(tuple(paddle.quat), (0.0, 0.0, 1.0)))
        axis = np.cross(have, want)
        s = float(np.linalg.norm(axis))
        if s > 1e-9:
            err = axis / s * math.atan2(s, float(np.dot(have, want)))
            qpos = data.qpos[self.p.root_qpos.start : self.p.joint_qpos.stop]
            turn = tr.reach.face_turn(qpos, err, self.wrist, hold_weight=cfg.hold_weight)
            self.face_offset = np.clip(cfg.gain * turn, -cfg.max_rad, cfg.max_rad)
        data.ctrl[self.wrist_ids] = self.wrist_base + self.face_offset

    def _tick(self, t_s: float, data: mujoco.MjData, paddle) -> bool:
        if t_s + 1e-9 < self.next_control_s:
            return False
        self.next_control_s += self.control_dt_s
        if self.next_control_s < t_s:
            self.next_control_s = t_s + self.control_dt_s
        self.body_xy = data.qpos[self.p.root_qpos][0:2].copy()
        root = data.qpos[self.p.root_qpos]
        # The body's lag behind what it was sent last tick (the same for both tracks).
        bias = None if self.last_ref_hinges is None else data.qpos[self.p.joint_qpos] - self.last_ref_hinges
        obs, refs = [], []
        for tr in self.tracks:
            ch = tr.choice
            if tr.reach is not None and ch is not None and t_s < ch.t_contact_s:
                tr.reach.update(
                    root, tr.reference.sample(t_s)[0], tr.reference.sample(ch.t_contact_s)[0],
                    *self._reach_target(tr), bias=bias,
                )  # fmt: skip
            o, ref_q, ref_v = self.observe(t_s, data, paddle, tr)
            obs.append(o)
            refs.append((ref_q, ref_v))
        actions = self.policy.act(np.stack(obs))
        ctrls, hinges = [], []
        for action, (ref_q, ref_v) in zip(actions, refs, strict=True):
            if self.mirror is not None:
                perm, sign = self.mirror[1]
                action = sign * action[perm]
            ctrls.append(self.law.ctrl(ref_q[7:], ref_v[6:], action))
            hinges.append(ref_q[7:])
        if len(ctrls) == 1:
            ctrl, sent = ctrls[0], hinges[0]
        else:
            # Eq. 8: phi on the universal track, 1 - phi on the commanded skill's, joint by joint.
            ch = self.tracks[0].choice
            self.phi = blend_weights(self.mix_action, t_s - ch.t_contact_s) if ch is not None else np.zeros(5)
            w = self.phi[self.groups]
            ctrl = w * ctrls[1] + (1 - w) * ctrls[0]
            sent = w * hinges[1] + (1 - w) * hinges[0]
        self.last_ref_hinges = np.asarray(sent, float).copy()
        data.ctrl[self.p.actuator_ids] = ctrl
        return True


def _mirror_state(state: list[np.ndarray], perm: np.ndarray, sign: np.ndarray) -> list[np.ndarray]:
    """Reflect a player's state and reference in the x-z plane; hinges through `a' = sign * a[perm]`."""
    root_q, root_v, hinges, hinge_v, paddle_pos, paddle_quat, paddle_vel, ref_q = (a.copy() for a in state)
    m = np.array([1.0, -1.0, 1.0])
    for q in (root_q, ref_q):
        q[:, 1] *= -1.0
        q[:, 4] *= -1.0  # (w, x, y, z) -> (w, -x, y, -z)
        q[:, 6] *= -1.0
    ref_q[:, 7:] = sign * ref_q[:, 7:][:, perm]
    root_v[:, 0:3] *= m
    root_v[:, 3:6] *= -m  # the local angular velocity is a pseudovector: (-wx, wy, -wz)
    paddle_quat[:, 1] *= -1.0
    paddle_quat[:, 3] *= -1.0
    return [
        root_q,
        root_v,
        sign * hinges[:, perm],
        sign * hinge_v[:, perm],
        paddle_pos * m,
        paddle_quat,
        paddle_vel * m,
        ref_q,
    ]


def load_controller(path: str | Path | None) -> Policy:
    """The tracking bundle for humanoids: `path`, or the shipped default."""
    path = Path(path) if path else DEFAULT_CONTROLLER
    if not path.exists():
        raise BundleError(f"{path}: no controller bundle there (the shipped one is {DEFAULT_CONTROLLER})")
    policy = load_bundle(path)
    if policy.kind != "imitation":
        raise BundleError(
            f"{path}: a {policy.kind!r} bundle; a humanoid player needs a tracking ('imitation') bundle"
        )
    return policy


def load_mixer(
    tracker_path: str | Path | None,
    path: str | Path = DEFAULT_MIXER,
    ball_control_path: str | Path = DEFAULT_BALL_CONTROL,
) -> Policy | None:
    """The mixer trained with this tracker and with the residual the player gets (`load_ball_control`
    of `ball_control_path`), or None (the commanded skill alone). A mixer from before the residual's
    sha256 was recorded is taken with any residual."""
    import hashlib

    policy = _load_tied(tracker_path, path, "mixer", MIXER_CONTEXT, "the mixer")
    if policy is None or "ball_control_sha256" not in policy.manifest:
        return policy
    residual = Path(ball_control_path)
    have = (
        hashlib.sha256(residual.read_bytes()).hexdigest()
        if residual.exists() and load_ball_control(tracker_path, residual) is not None
        else None
    )
    return policy if policy.manifest["ball_control_sha256"] == have else None


def load_ball_control(
    tracker_path: str | Path | None, path: str | Path = DEFAULT_BALL_CONTROL
) -> Policy | None:
    """The learned ball-control residual trained with this tracker, or None (analytic ball control only).

    A residual learned on one tracker's errors is wrong for another: the bundle records the sha256 of
    the tracker it was trained with, and only that tracker gets it.
    """
    return _load_tied(tracker_path, path, "ball_control", BALL_CONTEXT, "the ball control")


def _load_tied(tracker_path, path, kind: str, spec: Spec, who: str) -> Policy | None:
    """A bundle of `kind` trained on top of one tracker: None when absent or tied to another tracker."""
    import hashlib

    path = Path(path)
    if not path.exists():
        return None
    policy = load_bundle(path)
    if policy.kind != kind:
        raise BundleError(f"{path}: a {policy.kind!r} bundle where a {kind!r} one belongs")
    policy.check_observation(spec, who=who)
    tracker = Path(tracker_path) if tracker_path else DEFAULT_CONTROLLER
    if hashlib.sha256(tracker.read_bytes()).hexdigest() != policy.manifest.get("tracker_sha256"):
        return None
    return policy
