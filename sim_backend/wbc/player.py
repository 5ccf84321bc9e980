"""A humanoid that plays balls on the whole-body controller.

Per incoming ball: the analytic ball control (sim_backend.skill.ball_control) picks the stroke (skill,
variation, contact time, where on the floor the clip goes so that its paddle meets the ball, a small aim
yaw); the racket planner picks the face that sends the ball to the target with that stroke's swing
(`RacketPlanner.face_for_swing`); the footstep layer (sim_backend.wbc.stance) steps toward the stroke's
stance, landed 0.3 s before the contact, with the balance plan (sim_backend.wbc.balance) carrying the
centre of mass over the steps. The body follows the clip's posture where its feet are; from 0.5 s before
the contact the paddle task aims at the planner's point, face and the clip's swing. After the stroke
the player goes back to its ready stance at home. Every body step is one QP (sim_backend.wbc.body).

The interface is the skill controller's (reset, act, plan, serve_toss, plan_serve, can_replan), so
`HumanoidRuntime` and the drill run either.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import replace

import mujoco
import numpy as np

from sim_backend.ballistics.flight import BallState, predict
from sim_backend.skill.ball_control import (
    BallControl,
    StrokeChoice,
    far_half_centre,
    serve_toss_point,
)
from sim_backend.skill.catalog import skill_words
from sim_backend.skill.reference import Placement, Stroke, StrokeLibrary
from sim_backend.wbc import tasks as T
from sim_backend.wbc.aim import face_for_stroke, partial_turn, planner_faces
from sim_backend.wbc.balance import BalancePlan
from sim_backend.wbc.body import BodyController, Command, StepLog, SwingGoal
from sim_backend.wbc.choice import StanceChooser
from sim_backend.wbc.footsteps import FootStep
from sim_backend.wbc.player_config import WbcPlayerConfig
from sim_backend.wbc.rollout import predict_paddle, reaim
from sim_backend.wbc.segment import Blend, Segment
from sim_backend.wbc.stance import (
    authored_shift,
    com_drop,
    paced_library,
    reach_steps,
    split_reach,
    whole_body_library,
)
from sim_backend.wbc.track import ClipKinematics, ClipTrack, TrackSample, rotation_vector
from sim_backend.world.body_world import FALL_PELVIS_Z_M, PlayerIndex

# Stroke -> {player config: its ClipTrack at pace 1}; strokes are compared by identity and dropped with them.
_SHARED_TRACKS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


class WholeBodyPlayer:
    """One humanoid of a body world on motor actuators, playing balls with the whole-body controller."""

    def __init__(self, model: mujoco.MjModel, player: PlayerIndex, library: StrokeLibrary, physics, side: int,
                 facing_yaw: float, config: WbcPlayerConfig = WbcPlayerConfig()) -> None:  # fmt: skip
        self.model = model
        self.p = player
        self.cfg = config
        self.side = side
        self.facing_yaw = facing_yaw
        self.library = paced_library(
            whole_body_library(library) if config.feasible else library, dict(config.paces)
        )
        # The reaching variations only for the chooser (a commanded skill); serves and speed bounds play the usual.
        self.library, reach = split_reach(self.library, config.reach)
        self.control = BallControl(self.library, physics, config.limits)
        self.planner = self.control.planner
        self.lateral_sign = -1.0 if library.config.handedness == "left" else 1.0
        self.body = BodyController(model, player, config.weights, forward=False)
        self.kin = ClipKinematics(library.config)
        self._tracks: dict[tuple[int, float], ClipTrack] = {}
        self.ready = self.track(self.library.ready)
        if config.joint_speed_scale is not None:
            fastest = np.max([np.abs(self.track(st).qvel[:, 6:]).max(axis=0) for ss in self.library.strokes.values()
                              for st in ss], axis=0)  # fmt: skip
            self.body.qp.speed_limits = np.maximum(config.joint_speed_scale * fastest, config.min_joint_speed)
        ready0 = self.ready.sample(0.0, facing_yaw)
        self.home = ready0.feet_pos  # the ready stance's soles at home
        self.home_rot = ready0.feet_rot  # flat, facing the net: a swing foot's
        self.root_from_feet = ready0.qpos[0:3] - ready0.feet_pos.mean(axis=0)
        self.forward_limit = dict(config.max_forward_shift_m)
        feet0 = {id(st): self.track(st).feet_pos[0] for ss in [*self.library.strokes.values(), *reach.values()]
                 for st in ss}  # fmt: skip
        held = {}
        if config.choose_for_forward_limit:
            for sk, limit in self.forward_limit.items():
                for st in self.library.strokes.get(sk, []):
                    held[id(st)] = limit - float(authored_shift(st)[0])
        self.chooser = StanceChooser(self.control, feet0, config.timing, config.steps_before_contact_s,
                                     forward_limit=held, reaching=reach)  # fmt: skip
        self.segment: Segment | None = None
        self.steps: list[FootStep] = []
        self.balance: BalancePlan | None = None
        self.balance_end_s = -math.inf
        self.blend: Blend | None = None
        self.last_sample: TrackSample | None = None
        self.last: StepLog | None = None
        self.events: list[str] = []
        self.speed = ""  # the directed shot's speed class (sim_backend.strategy.base.SPEED_CLASSES)
        self.arc_m = 0.0  # and its arc: faces whose ball clears the net by less are refused
        self.spin = ""  # and its spin (top, back, side): faces not giving it refused, where one lands
        self.serve_plan = None
        self._data: mujoco.MjData | None = None
        self._t = 0.0  # the time of the last reset or step
        self._scratch: mujoco.MjData | None = None  # the rollouts' copy of the body world (`_predict_paddle`)
        self._rolling = False
        self.contacts: list[dict] = []  # per stroke, at its planned contact step (see `_contact_quality`)

    # -- pieces ------------------------------------------------------------------------------------------

    def track(self, stroke: Stroke, pace: float = 1.0) -> ClipTrack:
        key = (id(stroke), pace)
        if key not in self._tracks:
            if pace != 1.0:
                self._tracks[key] = self.track(stroke).paced(pace)
            else:
                # The forward kinematics of a clip once for every player of its body (the two players
                # of a match play the same feasible library's strokes): half a second per player.
                shared = _SHARED_TRACKS.setdefault(stroke, {})
                config = self.library.config
                if config not in shared:
                    shared[config] = ClipTrack(stroke.clip, config, self.kin)
                self._tracks[key] = shared[config]
        return self._tracks[key]

    def feet_now(self, data: mujoco.MjData) -> np.ndarray:
        return data.geom_xpos[self.body.qp.foot_geoms].copy()

    def _ready_segment(self, t_s: float, feet: np.ndarray) -> Segment:
        """The ready pose held where `feet` stand (the clip's soles centred on theirs)."""
        centre = self.home.mean(axis=0)
        shift = feet.mean(axis=0) - centre
        shift[2] = 0.0
        return Segment(
            self.ready, t_s, self.facing_yaw, shift, np.zeros(3), hold=True, clip_feet=self.home + shift
        )

    def _planted_feet(self, t_s: float, data: mujoco.MjData) -> tuple[np.ndarray, float]:
        """Where the feet will stand once the step in the air (if any) lands, and when."""
        feet = self.feet_now(data)
        t_free = t_s
        for s in self.steps:
            if s.t_lift_s <= t_s < s.t_land_s:
                feet[s.foot] = s.end
                t_free = s.t_land_s
        return feet, t_free

    def _move_to(self, t_s: float, data: mujoco.MjData, goal_feet: np.ndarray, t_done_s: float) -> np.ndarray:
        """Replace the steps not yet lifted by steps toward `goal_feet` landing by `t_done_s`; the feet's end."""
        kept = [s for s in self.steps if s.t_lift_s <= t_s < s.t_land_s]
        feet, t_free = self._planted_feet(t_s, data)
        new, end = reach_steps(feet, goal_feet, t_free, t_done_s, self.facing_yaw, self.cfg.timing)
        self.steps = kept + new
        if self.steps:
            now_feet = self.feet_now(data)
            com = data.subtree_com[self.body.qp.pelvis]
            height = float(com[2] - np.min(now_feet[:, 2]) + 0.03)
            self.balance = BalancePlan(t_s, now_feet, self.steps, height, self.cfg.timing.shift_s, hold_s=0.1)
            self.balance_end_s = self.steps[-1].t_land_s + self.cfg.timing.settle_s
        else:
            self.balance, self.balance_end_s = None, -math.inf
        return end

    def _switch(self, t_s: float, seg: Segment, blend_s: float) -> None:
        if self.last_sample is not None and blend_s > 0:
            b, old = self.blend, self.segment
            if b is not None and b.t0_s == t_s:  # another try at the same instant (see `plan`): its source
                src = b.source
            elif self.cfg.crossfade and b is None and old is not None and not old.hold and t_s < old.end_s:
                src = old  # a stroke still playing: crossfaded
            else:
                src = self.last_sample
            self.blend = Blend(src, t_s, blend_s)
        self.segment = seg

    def _sample(self, seg: Segment, t_s: float, data: mujoco.MjData) -> TrackSample:
        """What `seg` asks at `t_s`, its centre of mass lowered for the feet's stagger (`com_drop`)."""
        s = seg.sample(t_s)
        if seg.clip_feet is not None:
            s.com = s.com + com_drop(
                self._planted_feet(t_s, data)[0], seg.clip_feet, self.facing_yaw, self.cfg.com_drop_per_m
            )
        return s

    # -- the controller interface ------------------------------------------------------------------------

    def reset(self, t_s: float, data: mujoco.MjData) -> None:
        """Stand in the ready pose where the feet are (between points)."""
        mujoco.mj_forward(self.model, data)
        self._data, self._t = data, t_s
        self.steps, self.balance, self.balance_end_s = [], None, -math.inf
        self.blend, self.last_sample = None, None
        self.segment = self._ready_segment(t_s, self.feet_now(data))
        self.body.hold_qpos = None

    @property
    def choice(self) -> StrokeChoice | None:
        return None if self.segment is None else self.segment.choice

    def can_replan(self, t_s: float) -> bool:
        seg = self.segment
        return (
            seg is None
            or seg.choice is None
            or t_s < seg.t_contact_s - self.cfg.weights.contact_before_s
            or t_s > seg.t_contact_s + 0.1
        )

    def body_xy(self, data: mujoco.MjData) -> np.ndarray:
        """The pelvis of the ready stance where the feet stand (what ball control measures moves from)."""
        feet, _ = self._planted_feet(self._t, data)
        return (feet.mean(axis=0) + self.root_from_feet)[0:2]

    def plan(self, ball: BallState, bounced: bool, target_xy, skill: str | None, now_s: float,
             data: mujoco.MjData | None = None) -> bool:  # fmt: skip
        """Choose and schedule the stroke for `ball` (False: no stroke reaches it)."""
        data = data if data is not None else self._data
        states = self.control.strikable(ball, self.side, bounced)
        feet, t_free = self._planted_feet(now_s, data)
        found = self.chooser.choose(states, now_s, self.facing_yaw, feet, t_free, target_xy, skill,
                                    self.lateral_sign, self.body_xy(data))  # fmt: skip
        if found is None:
            return False
        gave_way = self.chooser.gave_way_m
        self._play(found.choice, target_xy, now_s, data, spin=self.spin)
        if self.spin and not math.isfinite(self.segment.aim_miss_m):
            self.events.append(f"t={now_s:.3f}: no face of the {found.choice.skill} chosen gives {self.spin}spin "
                               "and lands; played without")  # fmt: skip
            self._play(found.choice, target_xy, now_s, data)
        if not math.isfinite(self.segment.aim_miss_m):
            # No face of this stroke lands the ball: the next strokes in the chooser's order (the
            # commanded skill's other variations, then the ball's own skill), the first whose face does.
            for alt in self.chooser.alternatives(states, now_s, self.facing_yaw, feet, t_free, target_xy, skill,
                                                 self.lateral_sign, self.body_xy(data)):  # fmt: skip
                if alt.choice.stroke is found.choice.stroke:
                    continue
                self._play(alt.choice, target_xy, now_s, data)
                if math.isfinite(self.segment.aim_miss_m):
                    self.events.append(f"t={now_s:.3f}: another {alt.choice.skill} stroke instead of the "
                                       f"{found.choice.skill} chosen first (no face of its lands)")  # fmt: skip
                    break
            else:
                self._play(found.choice, target_xy, now_s, data, block=True)
        played = self.segment.choice.skill
        if skill is not None and played != skill:
            asked, first = skill_words(skill), skill_words(found.choice.skill)
            if played != found.choice.skill:
                why = f"no face of the {first} chosen first lands the ball"
            elif gave_way is not None and math.isfinite(gave_way):
                why = f"the {asked}'s stance was {gave_way:.2f} m beyond where the feet could step in time"
            else:
                why = f"no {asked} stroke could start in time"
            self.segment.why_other = why
        return True

    def played_skill(self) -> tuple[str | None, str | None]:
        """The skill of the stroke playing now (None: the ready stance) and, where it is not the skill asked
        for, why."""
        seg = self.segment
        if seg is None or seg.choice is None:
            return None, None
        return seg.choice.skill, seg.why_other

    def _play(self, choice: StrokeChoice, target_xy, now_s: float, data: mujoco.MjData,
              normal: np.ndarray | None = None, block: bool = False, spin: str = "") -> None:  # fmt: skip
        """Schedule `choice`: steps toward its stance, the clip placed, the contact window aimed (with the
        face `normal`, toward the ball, when given: a serve's)."""
        stroke = choice.stroke
        tr = self.track(stroke)
        shift = np.array(choice.shift, float)
        limit = self.forward_limit.get(choice.skill)
        if limit is not None:
            limit -= float(authored_shift(stroke)[0])  # the clip frame's forward is +x
            toward = np.array([math.cos(self.facing_yaw), math.sin(self.facing_yaw), 0.0])
            over = float(shift @ toward) - limit
            if over > 0:
                shift -= over * toward
        first = tr.sample(0.0, choice.yaw, shift)
        t_done = choice.t_contact_s - self.cfg.steps_before_contact_s
        end = self._move_to(now_s, data, first.feet_pos, t_done)
        offset = (end - first.feet_pos).mean(axis=0)
        offset[2] = 0.0
        best: tuple[float, Segment] | None = None
        starts = None if normal is not None else self._face_starts(choice.ball_at_contact(), target_xy)
        # `block`: every pace of this stroke was searched already, none lands (see `plan`): pace 1.0 (the
        # fallback if the block fails too), then the block.
        paces = (
            (1.0,)
            if normal is not None or block
            else dict(self.cfg.speed_paces).get(self.speed, self.cfg.swing_paces)
        )
        for pace, scale in [(p, 1.0) for p in paces] + ([(1.0, self.cfg.block_scale)] if block else []):
            tr = self.track(stroke, pace)
            seg = Segment(tr, choice.t_contact_s - stroke.contact_s / pace, choice.yaw, shift, offset, choice=choice,
                          t_contact_s=choice.t_contact_s, n_steps=len(self.steps), clip_feet=first.feet_pos,
                          slow_from_s=choice.t_contact_s + self.cfg.weights.contact_after_s,
                          slow=self.cfg.follow_through_pace * (1.0 if scale == 1.0 else self.cfg.block_follow), swing_scale=scale,
                          spin=spin)  # fmt: skip
            self._aim(seg, choice, target_xy, normal, starts)
            turn = float(np.linalg.norm(rotation_vector(seg.face_turn)))
            over = seg.aim_miss_m if seg.aim_miss_m > self.cfg.face_tolerance_m else 0.0
            cost = over + self.cfg.face_turn_cost_m_per_rad * turn
            if best is None or cost < best[0]:
                best = (cost, seg)
            if over == 0.0 and math.degrees(turn) <= self.cfg.max_face_turn_deg:
                break
        seg = best[1]
        seg.target_xy = None if target_xy is None else (float(target_xy[0]), float(target_xy[1]))
        seg.reaim = normal is None and seg.swing_scale == 1.0
        if block:  # the last try (see `plan`): no swing of any stroke tried lands the ball
            aim = far_half_centre(self.side) if target_xy is None else target_xy
            self.events.append(f"t={choice.t_contact_s:.3f}: no swing's face within {self.cfg.face_turn_limit_deg:.0f} deg of the clip's "
                               f"lands the ball on the far half (target {float(aim[0]):.2f}, {float(aim[1]):.2f}); "
                               + ("blocked" if seg.swing_scale < 1.0 else "the clip's face"))  # fmt: skip
        self._switch(now_s, seg, float(np.clip(seg.t0_s - now_s, 0.1, self.cfg.blend_s)))

    def _aim(self, seg: Segment, choice: StrokeChoice, target_xy, normal: np.ndarray | None = None,
             starts: list | None = None) -> None:  # fmt: skip
        """The contact-window goal: the clip's paddle path moved so that at the contact its centre is where
        the face that sends the ball to the target (with the clip's swing) touches the ball."""
        if target_xy is None:
            target_xy = far_half_centre(self.side)
        at = choice.ball_at_contact()
        c = seg.at_contact = seg.track.sample(seg.t_contact_s - seg.t0_s, seg.yaw, seg.shift)
        n_clip = c.paddle_rot[:, 2]  # the forehand face's normal
        swing = c.paddle_vel * seg.swing_scale
        toward = n_clip if np.dot(np.asarray(at.vel) - swing, n_clip) < 0 else -n_clip
        if normal is not None:
            n, miss = normal, 0.0
        else:
            plans = starts if starts is not None else self._face_starts(at, target_xy)
            n, miss = face_for_stroke(self.planner, at, swing, target_xy, toward, plans,
                                      self.cfg.face_tolerance_m, self.cfg.face_turn_cost_m_per_rad,
                                      math.radians(self.cfg.face_turn_limit_deg), self.arc_m, seg.spin)  # fmt: skip
        seg.aim_face(at.pos, np.asarray(n, float), miss)

    def act(self, t_s: float, data: mujoco.MjData, paddle=None) -> StepLog:
        """One body step: this instant's command to the QP; torques written to the motors. `data`'s position
        and velocity stages must be current (as mj_forward, or mj_step1 in BodyGroup.step, leave them)."""
        self._data, self._t = data, t_s
        if data.qpos[self.p.root_qpos.start + 2] < FALL_PELVIS_Z_M:
            # Fallen (the match voids the point): limp, no QP on a body lying on the floor or the table.
            data.ctrl[self.p.actuator_ids] = 0.0
            if not self.events or not self.events[-1].endswith("fallen; limp"):
                self.events.append(f"t={t_s:.3f}: fallen; limp")
            self.last = StepLog(t_s, "no solution (fallen)", self.body.qp.empty())
            return self.last
        seg = self.segment
        if seg is None:
            self.reset(t_s, data)
            seg = self.segment
        if seg.choice is not None and t_s > seg.end_s + self.cfg.recover_after_s:
            self._recover(t_s, data)
            seg = self.segment
        if (seg.reaim and self.cfg.reaim_before_s > 0 and not self._rolling
                and t_s >= seg.t_contact_s - self.cfg.reaim_before_s):  # fmt: skip
            seg.reaim = False
            self._reaim(t_s, data, seg)
        s = self._sample(seg, t_s, data)
        if self.blend is not None:
            if self.blend.done(t_s):
                self.blend = None
            else:
                src = self.blend.source
                s = self.blend.apply(
                    t_s, s, self._sample(src, t_s, data) if isinstance(src, Segment) else None
                )
        self.last_sample = s
        swing: dict[int, SwingGoal] = {}
        planted = [True, True]
        for st in self.steps:
            if st.t_lift_s <= t_s < st.t_land_s:
                pos, vel, acc = st.sample(t_s)
                swing[st.foot] = SwingGoal(pos, self.home_rot[st.foot], vel, acc)
                planted[st.foot] = False
        self.steps = [st for st in self.steps if t_s < st.t_land_s]
        w = self.cfg.weights
        goal, weight = None, w.paddle_free
        if seg.choice is not None and -w.contact_before_s <= t_s - seg.t_contact_s <= w.contact_after_s:
            goal, weight = self._window_goal(t_s, s, seg), w.paddle_contact
        com_plan = None
        if self.balance is not None and t_s < self.balance_end_s:
            plan, z = self.balance, (s.com[2], s.com_vel[2], s.com_acc[2])

            def com_plan(c, v, plan=plan, z=z, t=t_s):
                a = plan.com_acceleration(t, c, v)
                return (
                    np.array([c[0], c[1], z[0]]),
                    np.array([v[0], v[1], z[1]]),
                    np.array([a[0], a[1], z[2]]),
                )

        capture = com_plan is None or not self.cfg.plan_over_capture
        cmd = Command(s, tuple(planted), goal, weight, swing, None, com_plan, capture)
        if goal is not None and not seg.logged and t_s >= seg.t_contact_s - 0.5 * self.model.opt.timestep:
            seg.logged = True
            self.contacts.append(self._contact_quality(t_s, data, seg, goal))
        self.last = self.body.step(t_s, data, cmd)
        if self.last.status.startswith("no solution"):
            self.events.append(f"t={t_s:.3f}: {self.last.status}; safe hold")
        return self.last

    def _predict_paddle(self, t_s: float, data: mujoco.MjData, seg: Segment) -> np.ndarray | None:
        return predict_paddle(self, t_s, data, seg)

    def _reaim(self, t_s: float, data: mujoco.MjData, seg: Segment) -> None:
        reaim(self, t_s, data, seg)

    def _contact_quality(self, t_s: float, data: mujoco.MjData, seg: Segment, goal: T.PaddleGoal) -> dict:
        """The paddle against its goal at the planned contact step (what decides where the ball goes)."""
        mujoco.mj_forward(self.model, data)
        site = self.p.paddle_site_id
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, data, mujoco.mjtObj.mjOBJ_SITE, site, vel, 0)
        have_n = data.site_xmat[site].reshape(3, 3)[:, 2]
        cos = float(np.clip(have_n @ goal.rot[:, 2], -1.0, 1.0))
        return {
            "t_s": t_s,
            "skill": seg.choice.skill,
            "pos_error_m": float(np.linalg.norm(data.site_xpos[site] - goal.pos)),
            "face_error_deg": math.degrees(math.acos(cos)),
            "vel_error_mps": float(np.linalg.norm(vel[3:] - goal.vel)),
            "stance_offset_m": float(np.linalg.norm(seg.com_offset)),
            "steps": seg.n_steps,
            "paddle_shift_m": float(np.linalg.norm(seg.paddle_shift)),
            "aim_miss_m": float(seg.aim_miss_m),  # inf: no aimed face landed (the clip's face or a block)
            # The rollout's paddle velocity at this step (`_reaim`; None: none was made).
            "predicted_vel": None if seg.predicted_vel is None else [float(x) for x in seg.predicted_vel],
            "vel": [float(x) for x in vel[3:]],
        }

    def _face_starts(self, at: BallState, target_xy) -> list[tuple[np.ndarray, np.ndarray]]:
        return planner_faces(self.planner, at, far_half_centre(self.side) if target_xy is None else target_xy)

    def _window_goal(self, t_s: float, s: TrackSample, seg: Segment) -> T.PaddleGoal:
        """The clip's paddle where the feet put it (moved with the stance offset) at the window's start,
        carried over `aim_ramp_s` onto the planner's contact (point and face) by a smooth ramp."""
        w = self.cfg.weights
        u = float(np.clip((t_s - seg.t_contact_s + w.contact_before_s) / self.cfg.aim_ramp_s, 0.0, 1.0))
        u = u * u * (3.0 - 2.0 * u)
        stance = np.array([seg.com_offset[0], seg.com_offset[1], 0.0])
        r = partial_turn(seg.face_turn, u)
        k, c = 1.0 + u * (seg.swing_scale - 1.0), seg.at_contact  # a block: the path shrunk about the contact
        pos = c.paddle_pos + k * (s.paddle_pos - c.paddle_pos) if k != 1.0 else s.paddle_pos
        rot = partial_turn(s.paddle_rot @ c.paddle_rot.T, k) @ c.paddle_rot if k != 1.0 else s.paddle_rot
        return T.PaddleGoal(pos + (1 - u) * stance + u * seg.paddle_shift, r @ rot, k * s.paddle_vel,
                            k * r @ s.paddle_angvel, k * s.paddle_acc, k * r @ s.paddle_angacc)  # fmt: skip

    def _recover(self, t_s: float, data: mujoco.MjData) -> None:
        """After a stroke: step back toward the home stance and blend into the ready pose."""
        if self.cfg.recover_home:
            end = self._move_to(t_s, data, self.home, t_s + 1.0)
        else:
            end, _ = self._planted_feet(t_s, data)
        self._switch(t_s, self._ready_segment(t_s, end), self.cfg.recover_blend_s)

    # -- serves ------------------------------------------------------------------------------------------

    def serve_toss(self, toss_height_m: float, paddle_pos=None) -> tuple[float, float, float] | None:
        """Where to release a serve's toss so that a serve stroke played where the feet stand meets it
        (`serve_toss_point`); that serve is kept for `plan_serve`."""
        data = self._data
        found = serve_toss_point(self.control, self.facing_yaw, self.side, self.body_xy(data), toss_height_m,
                                 paddle_pos)  # fmt: skip
        self.serve_plan = None if found is None else found[1]
        return None if found is None else found[0]

    def plan_serve(self, strike: BallState, target_xy) -> bool:
        """Strike the tossed ball on its way down, so that it bounces on the own court and then on the
        opponent's near `target_xy`: the serve stroke, its contact time and the serve face are searched
        with the racket model and the flight predictor (`BallControl.choose_serve`)."""
        data = self._data
        now = strike.t_s
        pred = predict(strike, self.control.physics, duration_s=0.12, max_bounces=0)
        found = self.control.choose_serve(pred.states[::3], now, self.facing_yaw, self.body_xy(data), self.side,
                                          target_xy)  # fmt: skip
        if found is None and self.serve_plan is not None:
            sk, stroke, goal = self.serve_plan
            at = min(pred.states, key=lambda st: abs(st.pos[2] - goal.ball.pos[2]))
            shift = Placement.at_contact(stroke, at.t_s, np.asarray(at.pos), self.facing_yaw).shift
            found = (
                StrokeChoice(sk, stroke, at.t_s, at, self.facing_yaw, shift, None),
                replace(goal, ball=at),
            )
        self.serve_plan = None
        if found is None:
            return False
        choice, goal = found
        self._play(choice, goal.target, now, data, normal=np.asarray(goal.normal, float))
        return True
