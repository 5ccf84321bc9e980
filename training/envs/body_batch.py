"""N copies of a body world stepped in MuJoCo's threaded batch, with the players' paddle states read out."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np

from sim_backend.world.body_world import PADDLE_SENSOR_WIDTH, READY_KEY, BodyWorld


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4), w >= 0, of rotation matrices (..., 9) or (..., 3, 3)."""
    m = np.asarray(mat, dtype=float).reshape(*np.shape(mat)[: -1 if np.shape(mat)[-1] == 9 else -2], 3, 3)
    w = np.sqrt(np.maximum(0.0, 1.0 + m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2])) / 2
    x = np.sqrt(np.maximum(0.0, 1.0 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2])) / 2
    y = np.sqrt(np.maximum(0.0, 1.0 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2])) / 2
    z = np.sqrt(np.maximum(0.0, 1.0 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2])) / 2
    x = np.copysign(x, m[..., 2, 1] - m[..., 1, 2])
    y = np.copysign(y, m[..., 0, 2] - m[..., 2, 0])
    z = np.copysign(z, m[..., 1, 0] - m[..., 0, 1])
    q = np.stack([w, x, y, z], axis=-1)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


@dataclass
class PaddleStates:
    """World pose and velocity of each player's paddle frame: (n, players, ...)."""

    pos: np.ndarray
    quat: np.ndarray
    vel: np.ndarray
    angvel: np.ndarray


class BodyBatch:
    """The body world for N envs: set PD targets, step, read bodies and paddles."""

    def __init__(self, world: BodyWorld, n_envs: int, nthread: int = 1) -> None:
        self.world = world
        self.model = world.model
        self.n_envs = n_envs
        # Persistent: the next step continues from the stages the last one computed (no repeated work).
        self.batch = mujoco.batch.Batch(self.model, n_envs, nthread=nthread, persistent=True)
        self.qpos = self.batch.bind("qpos")
        self.qvel = self.batch.bind("qvel")
        self.ctrl = self.batch.bind("ctrl")
        # Output fields are copied out after every call once bound: only the paddles' sensors are.
        self.sensordata = self.batch.bind("sensordata")
        if self.sensordata.shape[1] != PADDLE_SENSOR_WIDTH * len(world.players):
            raise ValueError("the body world must carry the paddle sensors of body_world.PADDLE_SENSORS")
        self.key = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, READY_KEY)
        self.dt_s = float(self.model.opt.timestep)

    def reset_ready(self, ids: np.ndarray) -> None:
        """Every player in `ids` back in the ready pose, standing still, holding it."""
        # MuJoCo's batch takes sorted ids only; callers may give them in any order.
        self.batch.reset(np.sort(ids), keyframe=self.key, stage=mujoco.mjtStage.mjSTAGE_VEL)

    def step(self, n_substeps: int = 1) -> None:
        """Advance every env; afterwards positions and velocities of bodies and sites are current."""
        self.batch.step(nstep=n_substeps, stage=mujoco.mjtStage.mjSTAGE_VEL)

    def paddles(self) -> PaddleStates:
        """Paddle frames of every player, with their linear and angular velocity (world frame)."""
        d = self.sensordata.reshape(self.n_envs, -1, PADDLE_SENSOR_WIDTH)
        return PaddleStates(d[..., 0:3].copy(), d[..., 3:7].copy(), d[..., 7:10].copy(), d[..., 10:13].copy())

    def body_poses(self, player: int) -> tuple[np.ndarray, np.ndarray]:
        """World positions and (w, x, y, z) orientations of one player's 15 bodies: (n, 15, 3), (n, 15, 4)."""
        ids = self.world.players[player].body_ids
        pos = np.empty((self.n_envs, len(ids), 3))
        quat = np.empty((self.n_envs, len(ids), 4))
        for i in range(self.n_envs):
            data = self.batch.get_data(i)
            pos[i], quat[i] = data.xpos[ids], data.xquat[ids]
        return pos, quat
