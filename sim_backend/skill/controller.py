"""Humanoids that play strokes: a learned tracking policy follows a reference built from the stroke library.

The skill level's runtime (docs/training.md, "Runtime pieces training must match").
Per incoming ball the player's ball control
picks a stroke: the skill (the shot's, or forehand/backhand, drive/push/smash from where the ball
will be), one of the skill's reference variations, the time of contact, a shift of the whole clip on
the floor so that the clip's paddle meets the predicted ball, and a yaw that aims the return at the
shot's target (the racket impact model and the flight predictor score each candidate). The clip,
shifted and rotated, becomes the reference; the tracking policy pi(a | s, z) of the bundle turns it
into PD targets at 30 Hz (sim_backend.skill.tracking), exactly as in training (training/imitation/env.py).
Between strokes the player holds the last frame of the previous one.

Everything here is numpy and MuJoCo: the Blender add-on runs it without torch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from sim_backend.ballistics.flight import BallState, predict
from sim_backend.skill.ball_control import (
    BallControl,
    ReachGoal,
    StrokeChoice,
    apply_residual,
    ball_context,
    far_half_centre,
    serve_toss_point,
)
from sim_backend.skill.bundle import Policy, Segment, Spec
from sim_backend.skill.mixer import (
    MIXER_ACTION,
    MIXER_CONTEXT,
    MIXER_GROUPS,
    blend_weights,
    mixer_context,
    mixer_groups,
)
from sim_backend.skill.observations import mirror_state
from sim_backend.skill.reach import Reach, ReachConfig
from sim_backend.skill.reference import (
    TRACKER_OBS,
    Placement,
    Reference,
    Stroke,
    StrokeLibrary,
    footwork_before,
    rot_z,
    tracker_observation,
)
from sim_backend.skill.tracking import TrackingLaw
from sim_backend.world import quat
from sim_backend.world.dimensions import BALL, PADDLE
from sim_backend.world.humanoid import mirror_action_map


@dataclass(frozen=True)
class FaceLoopConfig:
    """The face, closed at the body's rate just before a contact (see `SkillController._steer_face`)."""

    window_s: float = 0.1  # from this long before the planned contact
    release_s: float = 0.05  # ... to this long after it
    gain: float = 3.0  # wrist targets: the last tick's plus this many times the measured wrist turn
    max_rad: float = 1.2  # per wrist joint
    hold_weight: float = 1.0  # metres of the paddle centre's move per radian of face turn (in the solve)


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
        """Where to release a serve's toss (`serve_toss_point`, from where the body stands); the serve
        found there is kept for `plan_serve`."""
        body = (
            self.body_xy if self.body_xy is not None else self.reference.sample(self.next_control_s)[0][0:2]
        )
        found = serve_toss_point(self.control, self.facing_yaw, self.side, body, toss_height_m, paddle_pos,
                                 strike_drop_m, clear_m)  # fmt: skip
        if found is None:
            self.serve_plan = None
            return None
        point, self.serve_plan = found
        return point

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
            state = mirror_state(state, *self.mirror[0])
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
        velocity, 2-5 times as many touched balls would have been returned (docs/training_runs.md,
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
            self.phi = (
                blend_weights(self.mix_action, t_s - ch.t_contact_s)
                if ch is not None
                else np.zeros(len(MIXER_GROUPS))
            )
            w = self.phi[self.groups]
            ctrl = w * ctrls[1] + (1 - w) * ctrls[0]
            sent = w * hinges[1] + (1 - w) * hinges[0]
        self.last_ref_hinges = np.asarray(sent, float).copy()
        data.ctrl[self.p.actuator_ids] = ctrl
        return True
