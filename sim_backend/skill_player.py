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
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from sim_backend import racket
from sim_backend.bundle import BundleError, Policy, Segment, Spec, load_bundle
from sim_backend.flight import BallState, landing, predict, table_rebound
from sim_backend.humanoid import mirror_action_map
from sim_backend.reference import (
    REPO,
    TRACKER_OBS,
    Placement,
    Reference,
    Stroke,
    StrokeLibrary,
    rot_z,
    time_scaled,
    tracker_observation,
)
from sim_backend.skills import check_skill
from sim_backend.tracking import TrackingLaw

DEFAULT_CONTROLLER = REPO / "presets" / "controllers" / "tracker.npz"
DEFAULT_BALL_CONTROL = REPO / "presets" / "controllers" / "ball_control.npz"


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
class StrokeChoice:
    skill: str
    stroke: Stroke
    t_contact_s: float
    ball: BallState
    yaw: float
    shift: np.ndarray
    predicted_landing: tuple[float, float] | None

    def placement(self) -> Placement:
        """The stroke placed so that its contact frame meets the ball (its clip starts `contact_s`
        before the contact; when that is past, the clip starts part-way)."""
        return Placement(self.stroke, self.t_contact_s - self.stroke.contact_s, self.yaw, self.shift)


def _start_move(stroke: Stroke, ball_pos: np.ndarray, rot: np.ndarray, body: np.ndarray) -> float:
    """How far the body must go on the floor to where `stroke` starts, placed to meet `ball_pos`
    (facing `rot`, not yet aimed)."""
    start_root = rot @ stroke.clip.qpos[0, 0:3] + ball_pos - rot @ stroke.contact_pos
    return float(np.hypot(start_root[0] - body[0], start_root[1] - body[1]))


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
    ) -> StrokeChoice | None:
        """A serve: every fourth variation of the four drives and pushes, a few contact times and aims;
        the one whose predicted ball bounces on `side`'s court and then nearest `target_xy` on the other."""
        rot = rot_z(facing_yaw)
        body = np.array([body_xy[0], body_xy[1], 0.0])
        best = None
        own = 0 if side == 0 else 1
        for sk in ("backhand_push", "forehand_push", "backhand_drive", "forehand_drive"):
            for stroke in self.library.strokes[sk][::4]:
                for s in states:
                    if s.t_s - now_s - stroke.contact_s < -self.config.max_late_s:
                        continue
                    b = np.asarray(s.pos)
                    move = _start_move(stroke, b, rot, body)
                    # The server stands still (the toss is too short a time to step).
                    if move > self.config.max_serve_move_m:
                        continue
                    for d in np.linspace(-self.config.max_aim_yaw_rad, self.config.max_aim_yaw_rad, 7):
                        yaw = facing_yaw + float(d)
                        imp = self._impact(stroke, s, yaw)
                        flight = predict(BallState(s.t_s, s.pos, imp.vel_out, imp.spin_out), self.physics,
                                         duration_s=1.5, dt_s=0.01, max_bounces=2)  # fmt: skip
                        bounces = flight.bounces
                        if len(bounces) < 2 or bounces[0].side != own or bounces[1].side == own:
                            continue
                        if flight.net_clearance_m is None or flight.net_clearance_m <= 0:
                            continue
                        land = bounces[1].state.pos
                        err = (
                            0.0
                            if target_xy is None
                            else math.hypot(land[0] - target_xy[0], land[1] - target_xy[1])
                        )
                        # (a turn about z keeps the clip's contact height)
                        cost = err + move + 0.5 * abs(s.pos[2] - stroke.contact_pos[2])
                        if best is None or cost < best[0]:
                            best = (cost, sk, stroke, s, yaw, (land[0], land[1]))
        if best is None:
            return None
        _, sk, stroke, s, yaw, land = best
        shift = Placement.at_contact(stroke, s.t_s, np.asarray(s.pos), yaw).shift
        return StrokeChoice(sk, stroke, s.t_s, s, yaw, shift, land)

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


class SkillController:
    """One humanoid's controller: tracking policy + reference + ball control; writes its actuators at 30 Hz."""

    def __init__(
        self,
        policy: Policy,
        library: StrokeLibrary,
        physics,
        side: int,
        player_index,
        facing_yaw: float,
    ) -> None:
        self.latent_size = max(policy.obs_spec.size - TRACKER_OBS.size, 0)
        expected = (
            Spec((*TRACKER_OBS.segments, Segment("latent", self.latent_size)))
            if self.latent_size
            else TRACKER_OBS
        )
        policy.check_observation(expected, who="the humanoid tracking player")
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
        self.next_control_s = 0.0
        self.reference: Reference | None = None
        self.choice: StrokeChoice | None = None
        # The learned ball control: anything with act((1, 23)) -> (1, 4) (a bundle, or a trainer's sampler).
        self.ball_policy = None
        self.body_xy: np.ndarray | None = None  # the pelvis on the floor at the last tick (world)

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
        self.reference = Reference(self._ready_segment(t_s, shift))
        self.choice = None
        self.body_xy = root[0:2].copy()
        self.next_control_s = t_s

    def plan(self, ball: BallState, bounced: bool, target_xy, skill: str | None, now_s: float) -> bool:
        states = self.control.strikable(ball, self.side, bounced)
        return self._schedule(states, now_s, target_xy, skill)

    def _schedule(self, states, now_s: float, target_xy, skill: str | None) -> bool:
        ref = self.reference
        ref.cancel_pending(now_s)
        body = self.body_xy if self.body_xy is not None else ref.sample(now_s)[0][0:2]
        cur = ref.current
        settled = ref.previous is None or now_s >= ref.blend_start_s + ref.blend_s
        if settled and now_s >= cur.t0_s + cur.stroke.clip.duration_s:
            # Holding after a stroke: the held pose moves to where the body stands, so the next
            # blend starts from the body rather than from where the last reference left it.
            drift = body - ref.sample(now_s)[0][0:2]
            cur.shift = cur.shift + np.array([drift[0], drift[1], 0.0])
        choice = self.control.choose(
            states, now_s, self.facing_yaw, body, target_xy, skill, self.lateral_sign
        )
        if choice is None and skill is not None:
            # The asked skill reaches nowhere near the ball: play whichever does (the shot's target stays).
            choice = self.control.choose(
                states, now_s, self.facing_yaw, body, target_xy, None, self.lateral_sign
            )
        if choice is None:
            return False
        if self.ball_policy is not None:
            ctx = ball_context(choice, now_s, self.facing_yaw, body, target_xy)
            choice = apply_residual(choice, self.ball_policy.act(ctx[None])[0], self.facing_yaw)
        self.choice = choice
        seg = choice.placement()
        footwork = self._footwork(seg, body, now_s)
        if footwork is not None:
            ref.play(footwork, now_s=now_s)
            ref.play(seg)
        else:
            ref.play(seg, now_s=now_s)
        return True

    def _footwork(self, seg: Placement, body: np.ndarray, now_s: float) -> Placement | None:
        """A side step (shuffle, or crossover for long moves) from the library, sped up to end by the
        stroke's start, when the stroke starts far to the side of the body; None when none fits."""
        cfg = self.control.config
        rot = rot_z(self.facing_yaw)
        start_root = seg.sample(seg.t0_s)[0][0:3]
        d = rot.T @ np.array([start_root[0] - body[0], start_root[1] - body[1], 0.0])
        if (
            abs(d[1]) < cfg.footwork_min_m
            or self.reference.current.stroke.clip.skill in self.library.footwork
        ):
            return None
        side = "left" if d[1] > 0 else "right"
        time_left = seg.t0_s + cfg.footwork_overlap_s - now_s
        for name in (f"crossover_{side}", f"shuffle_{side}") if abs(d[1]) > 0.6 else (f"shuffle_{side}",):
            clip_stroke = self.library.footwork.get(name)
            if clip_stroke is None or time_left <= 0:
                continue
            # Only the stepping part (first to last foot-contact change, a few frames either side).
            changes = np.nonzero(np.any(np.diff(clip_stroke.clip.foot_contact.astype(int), axis=0), axis=1))[
                0
            ]
            if len(changes) == 0:
                continue
            first = max(int(changes[0]) - 3, 0)
            last = min(int(changes[-1]) + 4, clip_stroke.clip.n_frames - 1)
            speed = max(1.0, (last - first) / clip_stroke.clip.fps / time_left)
            if speed > cfg.max_footwork_speed:
                continue
            fast = time_scaled(clip_stroke, speed)
            shift = np.array([body[0], body[1], 0.0]) - rot @ fast.clip.qpos[first, 0:3]
            shift[2] = 0.0
            return Placement(fast, now_s - first / fast.clip.fps, self.facing_yaw, shift)
        return None

    def plan_serve(self, strike: BallState, target_xy) -> bool:
        """Strike the tossed ball on its way down so that it bounces on the own court, then on the
        opponent's near `target_xy` (a legal serve): the stroke, contact time and aim are searched
        with the racket model and the flight predictor."""
        now = max(self.next_control_s - self.control_dt_s, 0.0)
        body = self.body_xy if self.body_xy is not None else self.reference.sample(now)[0][0:2]
        pred = predict(strike, self.control.physics, duration_s=0.12, max_bounces=0)
        choice = self.control.choose_serve(pred.states[::3], now, self.facing_yaw, body, self.side, target_xy)
        if choice is None:
            return False
        self.reference.cancel_pending(now)
        self.choice = choice
        seg = choice.placement()
        self.reference.play(seg, now_s=now)
        return True

    def observe(self, t_s: float, data: mujoco.MjData, paddle) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The policy's input (observation and latent) and the reference (qpos, qvel) of the next tick.

        The tracker was trained on a right-handed body: a left-hander's state and reference are
        mirrored in the x-z plane into a right-hander's before the policy sees them (`act` mirrors its
        output back), so one policy plays both hands.
        """
        p = self.p
        ref_q, ref_v, phase = self.reference.sample(t_s + self.control_dt_s)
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
        """At each control tick, set this player's PD targets; True when it acted."""
        if t_s + 1e-9 < self.next_control_s:
            return False
        self.next_control_s += self.control_dt_s
        if self.next_control_s < t_s:
            self.next_control_s = t_s + self.control_dt_s
        self.body_xy = data.qpos[self.p.root_qpos][0:2].copy()
        obs, ref_q, ref_v = self.observe(t_s, data, paddle)
        action = self.policy.act(obs[None])[0]
        if self.mirror is not None:
            perm, sign = self.mirror[1]
            action = sign * action[perm]
        data.ctrl[self.p.actuator_ids] = self.law.ctrl(ref_q[7:], ref_v[6:], action)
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


def load_ball_control(
    tracker_path: str | Path | None, path: str | Path = DEFAULT_BALL_CONTROL
) -> Policy | None:
    """The learned ball-control residual trained with this tracker, or None (analytic ball control only).

    A residual learned on one tracker's errors is wrong for another: the bundle records the sha256 of
    the tracker it was trained with, and only that tracker gets it.
    """
    import hashlib

    path = Path(path)
    if not path.exists():
        return None
    policy = load_bundle(path)
    if policy.kind != "ball_control":
        raise BundleError(f"{path}: a {policy.kind!r} bundle where a 'ball_control' one belongs")
    policy.check_observation(BALL_CONTEXT, who="the ball control")
    tracker = Path(tracker_path) if tracker_path else DEFAULT_CONTROLLER
    if hashlib.sha256(tracker.read_bytes()).hexdigest() != policy.manifest.get("tracker_sha256"):
        return None
    return policy
