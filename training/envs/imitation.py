"""Imitation: a humanoid tracks reference clips, with no ball (the first stage of the skill level).

Levers from DESIGN.md to cut samples: reference state initialisation (each episode starts at a random
frame of a random clip, with the clip's velocities), early termination (a fall, or the body drifting
`max_body_error_m` from the reference), PD targets relative to the reference pose (action = offset
from the clip's next hinge angles, scaled by `action_scale_rad`), observation normalisation (in the
runner), and a DeepMimic-style tracking reward: pose, joint velocity, end effectors and paddle, root.
The adversarial style reward of the paper's Eq. 1-4 is added on top by the learner.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from sim_backend.body_world import build_body_world
from sim_backend.bundle import Segment, Spec
from sim_backend.envs import StepResult, VecEnv
from sim_backend.envs import observations as obs_lib
from sim_backend.envs.body_batch import BodyBatch
from sim_backend.humanoid import BODY_NAMES, NUM_ACTUATED_DOF, joint_ranges_rad
from training.imitation.features import KEY_BODIES, frame_features
from training.motions.clip import MotionClip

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


OBS_SPEC = Spec(
    (
        Segment("body", obs_lib.HUMANOID_BODY_SIZE),
        Segment("reference_hinges_minus_current", NUM_ACTUATED_DOF),
        Segment("reference_root_offset", 3),
        Segment("clip_phase", 2),
    )
)
ACTION_SPEC = Spec((Segment("pd_target_offsets", NUM_ACTUATED_DOF),))


def _clip_velocities(model: mujoco.MjModel, adr: slice, vadr: slice, clip: MotionClip) -> np.ndarray:
    """Per-frame qvel of one player from its clip's qpos (forward differences, the last repeated)."""
    qvel = np.zeros((clip.n_frames, vadr.stop - vadr.start))
    full0, full1 = np.zeros(model.nq), np.zeros(model.nq)
    v = np.zeros(model.nv)
    for t in range(clip.n_frames - 1):
        full0[adr], full1[adr] = clip.qpos[t], clip.qpos[t + 1]
        mujoco.mj_differentiatePos(model, v, 1.0 / clip.fps, full0, full1)
        qvel[t] = v[vadr]
    qvel[-1] = qvel[-2]
    return qvel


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
        self.clip_qvel = [_clip_velocities(self.world.model, slice(p.root_qpos.start, p.joint_qpos.stop),
                                           slice(p.root_qvel.start, p.joint_qvel.stop), c) for c in self.clips]  # fmt: skip
        self.ranges = joint_ranges_rad(p.config)
        self.ee_bodies = np.array([p.body_ids[BODY_NAMES.index(n)] for n in END_EFFECTORS])
        self.rngs = [np.random.default_rng([seed, i]) for i in range(n_envs)]
        self.clip_index = np.zeros(n_envs, np.int64)
        self.start_s = np.zeros(n_envs)
        self.steps = np.zeros(n_envs, np.int64)
        self.obs_size = OBS_SPEC.size
        self.action_size = ACTION_SPEC.size
        self.reset()

    # ---- reference ----------------------------------------------------------------------------------
    def _frame(self, env: int, t_s: float) -> int:
        clip = self.clips[self.clip_index[env]]
        return min(int(round(t_s * clip.fps)), clip.n_frames - 1)

    def _reference(
        self, offset_steps: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Reference qpos (n, 38), qvel (n, 37), end effectors (n, 5, 3), paddle (n, 3) and phase (n,)."""
        qpos = np.zeros((self.n_envs, 38))
        qvel = np.zeros((self.n_envs, 37))
        ee = np.zeros((self.n_envs, len(END_EFFECTORS), 3))
        paddle = np.zeros((self.n_envs, 3))
        phase = np.zeros(self.n_envs)
        for i in range(self.n_envs):
            clip = self.clips[self.clip_index[i]]
            f = self._frame(i, self.start_s[i] + (self.steps[i] + offset_steps) * self.control_dt_s)
            qpos[i], qvel[i], paddle[i] = (
                clip.qpos[f],
                self.clip_qvel[self.clip_index[i]][f],
                clip.paddle_pos[f],
            )
            ee[i] = clip.body_pos[f, [BODY_NAMES.index(n) for n in END_EFFECTORS]]
            phase[i] = f / max(clip.n_frames - 1, 1)
        return qpos, qvel, ee, paddle, phase

    def _ended(self) -> np.ndarray:
        out = np.zeros(self.n_envs, bool)
        for i in range(self.n_envs):
            clip = self.clips[self.clip_index[i]]
            t = self.start_s[i] + (self.steps[i] + 1) * self.control_dt_s
            out[i] = t * clip.fps >= clip.n_frames - 1
        return out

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
            self.clip_index[i], self.start_s[i], self.steps[i] = c, f / clip.fps, 0
        self.bodies.reset_ready(ids)
        for i in ids:
            clip, f = self.clips[self.clip_index[i]], self._frame(i, self.start_s[i])
            self.bodies.qpos[i, p.root_qpos.start : p.joint_qpos.stop] = clip.qpos[f]
            self.bodies.qvel[i, p.root_qvel.start : p.joint_qvel.stop] = self.clip_qvel[self.clip_index[i]][f]
        self.bodies.batch.forward(np.sort(ids), stage=mujoco.mjtStage.mjSTAGE_VEL)

    def step(self, actions: np.ndarray) -> StepResult:
        actions = self._check_actions(actions, (self.n_envs, self.action_size))
        cfg, p = self.config, self.player
        target_qpos, _, _, _, _ = self._reference(1)
        ctrl = target_qpos[:, 7:] + cfg.action_scale_rad * np.clip(actions, -1.0, 1.0)
        self.bodies.ctrl[:, p.actuator_ids] = np.clip(ctrl, self.ranges[:, 0], self.ranges[:, 1])
        self.bodies.step(self.body_steps)
        self.steps += 1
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
        body, heading, root = obs_lib.humanoid_body(
            b.qpos[:, p.root_qpos], b.qvel[:, p.root_qvel], b.qpos[:, p.joint_qpos], b.qvel[:, p.joint_qvel],
            ps.pos[:, 0], ps.quat[:, 0], ps.vel[:, 0],
        )  # fmt: skip
        ref_qpos, _, _, _, phase = self._reference(1)
        offset = np.einsum("nij,nj->ni", heading, ref_qpos[:, 0:3] - root)
        obs = np.concatenate(
            [
                body,
                ref_qpos[:, 7:] - b.qpos[:, p.joint_qpos],
                offset,
                np.stack([np.sin(2 * np.pi * phase), np.cos(2 * np.pi * phase)], 1),
            ],
            axis=1,
        )
        return np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)
