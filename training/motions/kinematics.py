"""The simulation humanoid as one player in a body world, and clips made from its joint trajectories."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import mujoco
import numpy as np

from sim_backend.skill.motion_clip import FOOTWORK, FORMAT_VERSION, MotionClip, contact_summary
from sim_backend.world.body_world import BodyWorld, PlayerIndex, build_body_world, stance_x_m
from sim_backend.world.humanoid import BODY_NAMES, PlayerConfig, joint_names


@dataclass(frozen=True, eq=False)
class PlayerModel:
    """One player on side 0 of a body world: the model every clip is solved and checked on (hashed by identity)."""

    world: BodyWorld

    @property
    def model(self) -> mujoco.MjModel:
        return self.world.model

    @property
    def player(self) -> PlayerIndex:
        return self.world.players[0]

    @property
    def config(self) -> PlayerConfig:
        return self.player.config

    @property
    def stance_x_m(self) -> float:
        """The ready pelvis' x: clips are in this world frame."""
        return stance_x_m(0)

    def ready_qpos(self) -> np.ndarray:
        return self.world.ready_qpos()

    def name(self, kind: str) -> str:
        """The prefixed model name of a body, geom or site (e.g. 'paddle' -> 'p0_paddle')."""
        return f"{self.player.prefix}{kind}"


@cache
def player_model(config: PlayerConfig = PlayerConfig()) -> PlayerModel:
    """The cached single-player body world for `config` (a right-hander of 1.75 m by default)."""
    return PlayerModel(build_body_world([config]))


def forward_kinematics(pm: PlayerModel, qpos: np.ndarray) -> dict[str, np.ndarray]:
    """Per-frame body positions (T, 15, 3), paddle position (T, 3) and orientation (T, 4) of qpos (T, nq)."""
    model, p = pm.model, pm.player
    data = mujoco.MjData(model)
    t = qpos.shape[0]
    body_pos = np.empty((t, len(BODY_NAMES), 3))
    paddle_pos = np.empty((t, 3))
    paddle_quat = np.empty((t, 4))
    for f in range(t):
        data.qpos[:] = qpos[f]
        mujoco.mj_kinematics(model, data)
        body_pos[f] = data.xpos[p.body_ids]
        paddle_pos[f] = data.site_xpos[p.paddle_site_id]
        mujoco.mju_mat2Quat(paddle_quat[f], data.site_xmat[p.paddle_site_id])
    # One hemisphere throughout, so interpolating consumers never take the long way round.
    flip = np.cumprod(np.where(np.sum(paddle_quat[1:] * paddle_quat[:-1], axis=1) < 0, -1.0, 1.0))
    paddle_quat[1:] *= flip[:, None]
    return {"body_pos": body_pos, "paddle_pos": paddle_pos, "paddle_quat": paddle_quat}


def make_clip(
    pm: PlayerModel,
    qpos: np.ndarray,
    fps: float,
    skill: str,
    contact_frame: int,
    foot_contact: np.ndarray,
    generator: dict,
    name: str = "",
) -> MotionClip:
    """A validated clip from joint trajectories: forward kinematics, paddle velocity, contact summary."""
    fk = forward_kinematics(pm, qpos)
    # Second-order central differences (one-sided at the ends), as a consumer would resample them.
    paddle_vel = np.gradient(fk["paddle_pos"], 1.0 / fps, axis=0)
    meta = {
        "format_version": FORMAT_VERSION,
        "name": name,
        "handedness": pm.config.handedness,
        "height_m": pm.config.height_m,
        "joint_names": list(joint_names(pm.config)),
        "body_names": list(BODY_NAMES),
        "generator": generator,
        "frame": "body world, player 0: pelvis near x = -1.82 m facing +x, z up, metres",
    }
    if "phases" in generator.get("params", {}):
        meta["phases"] = generator["params"]["phases"]
    if skill not in FOOTWORK:
        meta["contact"] = contact_summary(fk["paddle_pos"], fk["paddle_quat"], paddle_vel, contact_frame)
    clip = MotionClip(
        fps=float(fps),
        qpos=qpos,
        body_pos=fk["body_pos"],
        paddle_pos=fk["paddle_pos"],
        paddle_quat=fk["paddle_quat"],
        paddle_vel=paddle_vel,
        foot_contact=np.asarray(foot_contact, dtype=bool),
        skill=skill,
        contact_frame=int(contact_frame),
        meta=meta,
    )
    clip.validate()
    return clip
