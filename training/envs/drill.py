"""The drill: one player (side 0) returns balls from a launcher to a random target on the far half.

An episode is one ball: launched at reset, it ends when the returned ball lands (or the ball is
missed, or `max_ball_s` passes); finished envs are reset with a new ball (and, for a humanoid
that fell, the ready pose). Reward: `hit_reward` at the player's first contact with the ball, then
`landing_reward * exp(-d^2 / (2 sigma^2))` when it lands on the far half d metres from the target.
Per-env random streams come from (seed, env index): the same seed gives bit-identical runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim_backend.ballistics.launcher import BallLauncher, LaunchSpec
from sim_backend.skill import observations as obs_lib
from sim_backend.world.ball_world import SURFACE_FLOOR, SURFACE_TABLE
from sim_backend.world.dimensions import TABLE
from sim_backend.world.physics import BallPhysics
from training.envs.arena_sim import ArenaSim, SideSpec
from training.envs.base import StepResult, VecEnv

# Outcome codes in info["outcome"].
RUNNING, LANDED, MISSED, TIMEOUT, FELL = 0, 1, 2, 3, 4


@dataclass(frozen=True)
class DrillConfig:
    """The drill's player, balls, targets and rewards."""

    player: SideSpec = SideSpec()
    launch: LaunchSpec = LaunchSpec()
    physics: BallPhysics = field(default_factory=BallPhysics)
    control_hz: float = 30.0
    target_depth_m: tuple[float, float] = (0.4, 1.15)  # from the net on the far half
    target_y_m: tuple[float, float] = (-0.55, 0.55)
    max_ball_s: float = 3.0
    hit_reward: float = 1.0
    landing_reward: float = 1.0
    landing_sigma_m: float = 0.25
    fall_height_m: float = 0.55  # a humanoid whose pelvis drops below this has fallen


class DrillEnv(VecEnv):
    """N drills stepped together (see module docstring)."""

    def __init__(
        self, n_envs: int, config: DrillConfig = DrillConfig(), seed: int = 0, nthread: int = 1
    ) -> None:
        self.n_envs = n_envs
        self.config = config
        self.sim = ArenaSim(n_envs, [config.player], config.physics, config.control_hz, nthread)
        self.launcher = BallLauncher(0, config.launch, config.physics)
        self.rngs = [np.random.default_rng([seed, i]) for i in range(n_envs)]
        self.humanoid = config.player.kind == "humanoid"
        body = obs_lib.HUMANOID_BODY_SIZE if self.humanoid else obs_lib.FLOATING_BODY_SIZE
        self.obs_size = body + obs_lib.BALL_SIZE + obs_lib.TARGET_SIZE
        self.action_size = config.player.action_size
        self.target_xy = np.zeros((n_envs, 2))
        self.hit = np.zeros(n_envs, bool)
        self.elapsed_s = np.zeros(n_envs)
        self.reset()

    # ---- episode bookkeeping ------------------------------------------------------------------------
    def reset(self, ids: np.ndarray | None = None) -> np.ndarray:
        ids = self._ids(ids)
        self._reset(ids, ids)
        return self._observe()[ids]

    def _reset(self, ids: np.ndarray, pose_ids: np.ndarray) -> None:
        """New balls in `ids`; humanoids in `pose_ids` (a subset) also back in the ready pose."""
        if len(ids) == 0:
            return
        cfg = self.config
        if self.humanoid and len(pose_ids):
            self.sim.bodies.reset_ready(pose_ids)
        else:
            ready = np.array([-(TABLE.half_length_m + 0.35), 0.0, TABLE.surface_z_m + 0.22])
            cmd = np.zeros((len(ids), 13))
            cmd[:, 0:3] = ready
            cmd[:, 3:7] = (0.7071067811865476, 0.0, 0.7071067811865476, 0.0)  # face toward +x
            self.sim.set_floating(0, cmd, ids)
        for i in ids:
            rng = self.rngs[i]
            launch = self.launcher.sample(rng)
            self.sim.ball.set_ball([i], launch.pos, launch.vel, launch.spin)
            self.target_xy[i] = (rng.uniform(*cfg.target_depth_m), rng.uniform(*cfg.target_y_m))
        self.hit[ids] = False
        self.elapsed_s[ids] = 0.0

    # ---- stepping ------------------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> StepResult:
        actions = self._check_actions(actions, (self.n_envs, self.action_size))
        if self.humanoid:
            self.sim.set_humanoid_targets(0, actions)
        else:
            self.sim.set_floating(0, actions)
        cfg = self.config
        reward = np.zeros(self.n_envs)
        outcome = np.zeros(self.n_envs, np.int64)
        landing_error = np.full(self.n_envs, np.nan)
        for contacts in self.sim.step():
            for env, surface, pos in zip(contacts.env, contacts.surface, contacts.pos, strict=True):
                if outcome[env] != RUNNING:
                    continue
                if surface == 3:
                    if not self.hit[env]:
                        self.hit[env] = True
                        reward[env] += cfg.hit_reward
                elif surface == SURFACE_TABLE:
                    if self.hit[env] and pos[0] > 0:
                        d = float(np.hypot(*(pos[:2] - self.target_xy[env])))
                        landing_error[env] = d
                        reward[env] += cfg.landing_reward * np.exp(-(d**2) / (2 * cfg.landing_sigma_m**2))
                        outcome[env] = LANDED
                    elif self.hit[env]:
                        outcome[env] = MISSED  # the return bounced on the player's own half
                elif surface == SURFACE_FLOOR:
                    outcome[env] = MISSED
        self.elapsed_s += self.sim.control_dt_s
        outcome[(outcome == RUNNING) & (self.elapsed_s > cfg.max_ball_s)] = TIMEOUT
        fallen = np.zeros(self.n_envs, bool)
        if self.humanoid:
            pelvis_z = self.sim.bodies.qpos[:, self.sim.bodies.world.players[0].root_qpos.start + 2]
            # NaN compares False: a diverged body counts as fallen and is reset to the ready pose.
            fallen = ~(pelvis_z >= cfg.fall_height_m) | ~np.all(np.isfinite(self.sim.bodies.qvel), axis=1)
            outcome[(outcome == RUNNING) & fallen] = FELL
        bad = ~np.all(np.isfinite(self.sim.ball.qvel), axis=1)
        outcome[(outcome == RUNNING) & bad] = TIMEOUT
        done = outcome != RUNNING
        info = {"outcome": outcome, "hit": self.hit.copy(), "landing_error_m": landing_error}
        # A new ball for every finished env; the ready pose only for a humanoid that fell (module docstring).
        self._reset(np.nonzero(done)[0], np.nonzero(done & fallen)[0])
        return StepResult(self._observe().astype(np.float32), reward, done, info)

    def _observe(self) -> np.ndarray:
        pos, quat, vel, _ = self.sim.paddle_states()
        ball_pos, ball_vel = self.sim.ball.ball_pos, self.sim.ball.ball_vel
        if self.humanoid:
            b = self.sim.bodies
            p = b.world.players[0]
            body, heading, root = obs_lib.humanoid_body(
                b.qpos[:, p.root_qpos], b.qvel[:, p.root_qvel], b.qpos[:, p.joint_qpos], b.qvel[:, p.joint_qvel],
                pos[:, 0], quat[:, 0], vel[:, 0],
            )  # fmt: skip
        else:
            body, heading, root = obs_lib.floating_body(0, pos[:, 0], quat[:, 0], vel[:, 0])
        return np.concatenate(
            [
                body,
                obs_lib.ball_part(heading, root, pos[:, 0], ball_pos, ball_vel),
                obs_lib.target_part(heading, ball_pos, self.target_xy),
            ],
            axis=-1,
        ).astype(np.float32)
