"""Imitation: a humanoid tracks reference clips, with no ball (the first stage of the skill level).

Levers from DESIGN.md to cut samples: reference state initialisation (each episode starts at a random
frame of a random clip, with the clip's velocities), early termination (a fall, or the body drifting
`max_body_error_m` from the reference), PD targets relative to the reference pose (action = offset
from the reference's next hinge angles, scaled by `action_scale_rad`, led by the reference velocity
as in sim_backend.skill.tracking), observation normalisation (in the runner), and a DeepMimic-style
tracking reward: pose, joint velocity, end effectors and paddle, root. The adversarial style reward
of the paper's Eq. 1-4 is added on top by the learner.

With `sequence=True` the reference is what the runtime players play (sim_backend.skill.reference): after
each clip a random next one, rotated up to `max_yaw_rad` and shifted up to `max_shift_m` on the floor,
started part-way into its ready phase and blended in, so the policy learns to step between strokes.
With `footwork=True` as well, a stroke's contact comes a ball's lead time after the chain and the
runtime's side step goes first where the stroke starts to the side of the body (one runtime stroke
may move the body up to 0.6 m, sim_backend.skill.ball_control.BallControlLimits.max_shift_m; raise
`max_shift_m` to match).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from sim_backend.skill.bundle import Segment, Spec
from sim_backend.skill.motion_clip import FOOTWORK, MotionClip
from sim_backend.skill.reference import (
    TRACKER_OBS,
    Placement,
    Reference,
    ReferenceKinematics,
    Stroke,
    footwork_before,
    tracker_observation,
)
from sim_backend.skill.tracking import TrackingLaw
from sim_backend.world.body_world import build_body_world
from sim_backend.world.humanoid import BODY_NAMES, NUM_ACTUATED_DOF, joint_ranges_rad
from training.envs import StepResult, VecEnv
from training.envs.body_batch import BodyBatch
from training.imitation.features import KEY_BODIES, frame_features

END_EFFECTORS = ("head", "right_hand", "left_hand", "right_foot", "left_foot")
BODY_DT_S = 1.0 / 240.0


@dataclass(frozen=True)
class ImitationConfig:
    """Control, termination and reward settings of the imitation env."""

    control_hz: float = 30.0
    action_scale_rad: float = 0.5
    max_steps: int = 300
    fall_height_m: float = 0.55
    max_body_error_m: float = 0.4
    pose_weight: float = 0.5
    velocity_weight: float = 0.05
    end_effector_weight: float = 0.2
    paddle_weight: float = 0.1
    root_weight: float = 0.15
    velocity_feedforward: bool = True
    sequence: bool = False
    max_shift_m: float = 0.3
    max_yaw_rad: float = 0.35
    max_late_start_s: float = 0.25
    max_hold_s: float = 0.4
    # Sequence mode as the runtime plays a rally: the next stroke's contact comes `lead_s` after the
    # chain, and a side step (sim_backend.skill.reference.footwork_before, sped up as needed) goes first
    # when the stroke starts to the side of where the body stands.
    footwork: bool = False
    lead_s: tuple[float, float] = (0.4, 1.0)


OBS_SPEC = TRACKER_OBS
ACTION_SPEC = Spec((Segment("pd_target_offsets", NUM_ACTUATED_DOF),))


class ImitationEnv(VecEnv):
    """N humanoids, each tracking a random stretch of one of `clips` (all of one handedness and height)."""

    def __init__(
        self, n_envs: int, clips: Sequence[MotionClip], config: ImitationConfig = ImitationConfig(), seed: int = 0,
        nthread: int = 1,
    ) -> None:  # fmt: skip
        if not clips:
            raise ValueError("ImitationEnv needs at least one clip")
        configs = {c.config for c in clips}
        if len(configs) != 1:
            raise ValueError(
                f"all clips must be of one player (handedness and height), got {sorted(map(str, configs))}"
            )
        self.n_envs = n_envs
        self.config = config
        self.clips = list(clips)
        self.world = build_body_world([clips[0].config], BODY_DT_S)
        self.bodies = BodyBatch(self.world, n_envs, nthread=nthread)
        self.xpos = self.bodies.batch.bind("xpos")
        p = self.world.players[0]
        self.player = p
        self.body_steps = round(1.0 / (config.control_hz * BODY_DT_S))
        self.control_dt_s = self.body_steps * BODY_DT_S
        adr = slice(p.root_qpos.start, p.joint_qpos.stop)
        vadr = slice(p.root_qvel.start, p.joint_qvel.stop)
        self.strokes = [Stroke.from_clip(c, self.world.model, adr, vadr) for c in self.clips]
        self.footwork = {st.clip.skill: st for st in self.strokes if st.clip.skill in FOOTWORK}
        self.clip_qvel = [st.qvel for st in self.strokes]
        self.kinematics = ReferenceKinematics(p.config)
        self.ee_index = [BODY_NAMES.index(n) for n in END_EFFECTORS]
        self.refs: list[Reference | None] = [None] * n_envs
        self.time_s = np.zeros(n_envs)
        self.ranges = joint_ranges_rad(p.config)
        self.law = TrackingLaw(p.config, config.action_scale_rad, config.velocity_feedforward)
        self.ee_bodies = np.array([p.body_ids[BODY_NAMES.index(n)] for n in END_EFFECTORS])
        self.rngs = [np.random.default_rng([seed, i]) for i in range(n_envs)]
        self.clip_index = np.zeros(n_envs, np.int64)
        self.steps = np.zeros(n_envs, np.int64)
        self.next_at = np.full(n_envs, np.inf)
        self.obs_size = OBS_SPEC.size
        self.action_size = ACTION_SPEC.size
        self.reset()

    # ---- reference ----------------------------------------------------------------------------------
    def _reference(
        self, offset_steps: int, kinematics: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Reference qpos (n, 38), qvel (n, 37), end effectors (n, 5, 3), paddle (n, 3) and phase (n,);
        without `kinematics` the end effectors and paddle are left at zero (no forward kinematics)."""
        qpos = np.zeros((self.n_envs, 38))
        qvel = np.zeros((self.n_envs, 37))
        ee = np.zeros((self.n_envs, len(END_EFFECTORS), 3))
        paddle = np.zeros((self.n_envs, 3))
        phase = np.zeros(self.n_envs)
        for i in range(self.n_envs):
            qpos[i], qvel[i], phase[i] = self.refs[i].sample(
                self.time_s[i] + offset_steps * self.control_dt_s
            )
            if kinematics:
                ee[i], paddle[i] = self.kinematics(qpos[i], self.ee_index)
        return qpos, qvel, ee, paddle, phase

    def _ended(self) -> np.ndarray:
        """Clip mode: the episode's clip has played to its end."""
        if self.config.sequence:
            return np.zeros(self.n_envs, bool)
        out = np.zeros(self.n_envs, bool)
        for i in range(self.n_envs):
            cur = self.refs[i].current
            out[i] = (
                self.time_s[i] + self.control_dt_s - cur.t0_s
            ) * cur.stroke.clip.fps >= cur.stroke.clip.n_frames - 1
        return out

    def _chain(self) -> None:
        """Sequence mode: after a clip (and an optional hold) comes a random next one, placed and blended."""
        cfg = self.config
        for i in range(self.n_envs):
            ref, t, rng = self.refs[i], self.time_s[i], self.rngs[i]
            cur = ref.current
            if not np.isfinite(self.next_at[i]):
                if t < cur.t0_s + cur.stroke.clip.duration_s - ref.min_blend_s:
                    continue
                self.next_at[i] = t + rng.uniform(0.0, cfg.max_hold_s)
            if t < self.next_at[i]:
                continue
            c = int(rng.integers(len(self.strokes)))
            stroke = self.strokes[c]
            r = cfg.max_shift_m * np.sqrt(rng.uniform())
            a = rng.uniform(0, 2 * np.pi)
            yaw = float(rng.uniform(-cfg.max_yaw_rad, cfg.max_yaw_rad))
            # Where this clip's contact point would be with no move, then moved by (r, a) on the floor.
            here = cur.world_point(stroke.contact_pos) + np.array([r * np.cos(a), r * np.sin(a), 0.0])
            if cfg.footwork and stroke.clip.contact_frame >= 0:
                # The contact a ball's lead time away, the clip started late when that is too soon.
                t_contact = max(t + rng.uniform(*cfg.lead_s), t - cfg.max_late_start_s + stroke.contact_s)
                seg = Placement.at_contact(stroke, t_contact, here, cur.yaw + yaw)
                body = self.bodies.qpos[i, self.player.root_qpos][0:2]
                step = footwork_before(self.footwork, ref, seg, body, t, seg.yaw)
                if step is not None:
                    ref.play(step, now_s=t)
                    ref.play(seg)
                else:
                    ref.play(seg, now_s=t)
            else:
                late = rng.uniform(0.0, cfg.max_late_start_s)
                ref.play(
                    Placement.at_contact(stroke, t - late + stroke.contact_s, here, cur.yaw + yaw), now_s=t
                )
            self.clip_index[i] = c
            self.next_at[i] = np.inf

    # ---- episodes -----------------------------------------------------------------------------------
    def reset(self, ids: np.ndarray | None = None) -> np.ndarray:
        ids = self._ids(ids)
        self._reset(ids)
        return self._observe()[ids]

    def _reset(self, ids: np.ndarray) -> None:
        if len(ids) == 0:
            return
        p = self.player
        for i in ids:
            rng = self.rngs[i]
            c = int(rng.integers(len(self.clips)))
            clip = self.clips[c]
            f = int(rng.integers(max(clip.n_frames - 2, 1)))
            self.clip_index[i], self.steps[i], self.time_s[i] = c, 0, 0.0
            self.refs[i] = Reference(Placement(self.strokes[c], -f / clip.fps, 0.0, np.zeros(3)))
            self.next_at[i] = np.inf
        self.bodies.reset_ready(ids)
        for i in ids:
            q, v, _ = self.refs[i].sample(0.0)
            self.bodies.qpos[i, p.root_qpos.start : p.joint_qpos.stop] = q
            self.bodies.qvel[i, p.root_qvel.start : p.joint_qvel.stop] = v
        self.bodies.batch.forward(np.sort(ids), stage=mujoco.mjtStage.mjSTAGE_VEL)

    def step(self, actions: np.ndarray) -> StepResult:
        actions = self._check_actions(actions, (self.n_envs, self.action_size))
        cfg, p = self.config, self.player
        # The next reference, as the last observation showed it to the policy (see `_observe`).
        target_qpos, target_qvel = self._next_reference
        self.bodies.ctrl[:, p.actuator_ids] = self.law.ctrl(target_qpos[:, 7:], target_qvel[:, 6:], actions)
        self.bodies.step(self.body_steps)
        self.steps += 1
        self.time_s += self.control_dt_s
        ref_qpos, ref_qvel, ref_ee, ref_paddle, _ = self._reference(0)
        qpos, qvel = self.bodies.qpos, self.bodies.qvel
        hinge_err = np.sum((qpos[:, p.joint_qpos] - ref_qpos[:, 7:]) ** 2, axis=1)
        vel_err = np.sum((qvel[:, p.joint_qvel] - ref_qvel[:, 6:]) ** 2, axis=1)
        ee_err = np.sum((self.xpos[:, self.ee_bodies] - ref_ee) ** 2, axis=(1, 2))
        paddle_err = np.sum((self.bodies.paddles().pos[:, 0] - ref_paddle) ** 2, axis=1)
        root_err = np.sum((qpos[:, p.root_qpos][:, 0:3] - ref_qpos[:, 0:3]) ** 2, axis=1)
        reward = (
            cfg.pose_weight * np.exp(-2.0 * hinge_err / NUM_ACTUATED_DOF * 10)
            + cfg.velocity_weight * np.exp(-0.1 * vel_err / NUM_ACTUATED_DOF * 10)
            + cfg.end_effector_weight * np.exp(-40.0 * ee_err / len(END_EFFECTORS))
            + cfg.paddle_weight * np.exp(-40.0 * paddle_err)
            + cfg.root_weight * np.exp(-20.0 * root_err)
        )
        body_err = np.sqrt(np.mean(np.sum((self.xpos[:, self.ee_bodies] - ref_ee) ** 2, axis=2), axis=1))
        pelvis_z = qpos[:, p.root_qpos.start + 2]
        finite = np.all(np.isfinite(qpos), axis=1) & np.all(np.isfinite(qvel), axis=1)
        # NaN compares False: a diverged body terminates like a fall.
        failed = ~finite | ~(pelvis_z >= cfg.fall_height_m) | ~(body_err <= cfg.max_body_error_m)
        reward = np.where(finite, reward, 0.0)
        timeout = (self.steps >= cfg.max_steps) | self._ended()
        done = failed | timeout
        # The transition's end state, before done envs are reset (the style discriminator's input).
        info = {
            "failed": failed,
            "timeout": timeout & ~failed,
            "body_error_m": body_err,
            "tracking_reward": reward,
            "motion_features": self.motion_features(),
        }
        self._reset(np.nonzero(done)[0])
        if self.config.sequence:
            self._chain()
        return StepResult(self._observe(), reward, done, info)

    def motion_features(self) -> np.ndarray:
        """(n, FRAME_SIZE) style features of the current state (training.imitation.features)."""
        p, b = self.player, self.bodies
        key = self.xpos[:, [p.body_ids[BODY_NAMES.index(n)] for n in KEY_BODIES]]
        qpos = b.qpos[:, p.root_qpos.start : p.joint_qpos.stop]
        qvel = b.qvel[:, p.root_qvel.start : p.joint_qvel.stop]
        return np.nan_to_num(frame_features(qpos, qvel, key))

    def _observe(self) -> np.ndarray:
        p, b = self.player, self.bodies
        ps = b.paddles()
        ref_qpos, ref_qvel, _, _, phase = self._reference(1, kinematics=False)
        # Kept for the next step's PD targets: every step and reset ends with an observation.
        self._next_reference = (ref_qpos, ref_qvel)
        return tracker_observation(
            b.qpos[:, p.root_qpos], b.qvel[:, p.root_qvel], b.qpos[:, p.joint_qpos], b.qvel[:, p.joint_qvel],
            ps.pos[:, 0], ps.quat[:, 0], ps.vel[:, 0], ref_qpos, phase,
        )  # fmt: skip
