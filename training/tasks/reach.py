"""Floating reach: a paddle with no body learns to meet launched balls (the smoke task of the RL stack).

The action is the paddle's velocity (3, scaled by `speed_mps`), integrated by the wrapper into the
13-D floating-paddle command of sim_backend's DrillEnv; the face keeps pointing at the far end. The
reward adds the drill's own (hit, landing) to a dense term exp(-d^2 / (2 sigma^2)) in the
paddle-to-ball distance d, so that learning shows within a few tens of thousands of samples.
"""

from __future__ import annotations

import numpy as np

from sim_backend.skill.bundle import Segment, Spec
from sim_backend.world.dimensions import TABLE
from training.envs import DrillConfig, DrillEnv, SideSpec, StepResult, VecEnv

READY = np.array([-(TABLE.half_length_m + 0.35), 0.0, TABLE.surface_z_m + 0.22])
FACE_FORWARD = np.array([0.7071067811865476, 0.0, 0.7071067811865476, 0.0])  # paddle z along +x
BOX_LO = READY + np.array([-0.6, -0.9, -0.3])
BOX_HI = READY + np.array([0.6, 0.9, 0.6])
OBS_SPEC = Spec((Segment("paddle", 9), Segment("ball", 9), Segment("target", 3)))
ACTION_SPEC = Spec((Segment("paddle_velocity", 3),))


class FloatingReach(VecEnv):
    def __init__(self, n_envs: int, seed: int = 0, speed_mps: float = 4.0, sigma_m: float = 0.3) -> None:
        self.env = DrillEnv(n_envs, DrillConfig(player=SideSpec("floating"), control_hz=30.0), seed=seed)
        self.n_envs = n_envs
        self.obs_size = self.env.obs_size
        self.action_size = 3
        self.speed_mps = speed_mps
        self.sigma_m = sigma_m
        self.pos = np.tile(READY, (n_envs, 1))

    def reset(self, ids: np.ndarray | None = None) -> np.ndarray:
        ids = self._ids(ids)
        self.pos[ids] = READY
        return self.env.reset(ids)

    def step(self, actions: np.ndarray) -> StepResult:
        actions = self._check_actions(actions, (self.n_envs, 3))
        vel = np.clip(actions, -1.0, 1.0) * self.speed_mps
        dt = self.env.sim.control_dt_s
        target = np.clip(self.pos + vel * dt, BOX_LO, BOX_HI)
        vel = (target - self.pos) / dt
        cmd = np.concatenate(
            [self.pos, np.tile(FACE_FORWARD, (self.n_envs, 1)), vel, np.zeros((self.n_envs, 3))], 1
        )
        result = self.env.step(cmd)
        self.pos = target
        self.pos[result.done] = READY
        gap = np.linalg.norm(result.obs[:, 15:18], axis=1)  # "ball minus paddle" of the observation
        shaped = np.exp(-(gap**2) / (2 * self.sigma_m**2))
        return StepResult(result.obs, result.reward + shaped, result.done, result.info)
