"""Humanoid players in a match: the body world stepped beside the ball world, paddles read from the hands.

Until learned controllers are shipped (the skill-controller issue) a humanoid holds its ready pose
under PD control: it stands, is recorded and can be baked, but it does not strike the ball.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from sim_backend.body_world import PADDLE_SENSOR_WIDTH, READY_KEY, build_body_world
from sim_backend.flight import BallState
from sim_backend.floating_player import PaddleCommand
from sim_backend.humanoid import BODY_NAMES, PlayerConfig, joint_names
from sim_backend.planner import RacketPlanner
from sim_backend.recording import PlayerInfo
from sim_backend.settings import PlayerSpec


class BodyGroup:
    """The body world of a match's humanoid players (one MjData), stepped at its own timestep."""

    def __init__(self, configs: Sequence[PlayerConfig], sides: Sequence[int]) -> None:
        self.world = build_body_world(configs, sides=sides)
        self.model = self.world.model
        self.data = mujoco.MjData(self.model)
        mujoco.mj_resetDataKeyframe(self.model, self.data, self.model.key(READY_KEY).id)
        mujoco.mj_forward(self.model, self.data)
        self.dt_s = float(self.model.opt.timestep)
        self.index_of_side = {side: i for i, side in enumerate(sides)}
        self.diverged = False

    def step(self) -> None:
        mujoco.mj_step(self.model, self.data)
        if not (np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))):
            self.diverged = True
        # The paddle sensors of the new state (mj_step leaves them describing the previous one).
        mujoco.mj_fwdPosition(self.model, self.data)
        mujoco.mj_sensorPos(self.model, self.data)
        mujoco.mj_fwdVelocity(self.model, self.data)
        mujoco.mj_sensorVel(self.model, self.data)

    def paddle(self, side: int) -> PaddleCommand:
        """Pose and velocity of the paddle in the hand of the player on `side` (the body world's paddle sensors)."""
        i = self.index_of_side[side] * PADDLE_SENSOR_WIDTH
        d = self.data.sensordata[i : i + PADDLE_SENSOR_WIDTH]
        return PaddleCommand(tuple(d[0:3]), tuple(d[3:7]), tuple(d[7:10]), tuple(d[10:13]))

    def body_poses(self, side: int) -> tuple[np.ndarray, np.ndarray]:
        p = self.world.players[self.index_of_side[side]]
        return self.data.xpos[p.body_ids].copy(), self.data.xquat[p.body_ids].copy()

    def qpos(self, side: int) -> np.ndarray:
        p = self.world.players[self.index_of_side[side]]
        return np.concatenate([self.data.qpos[p.root_qpos], self.data.qpos[p.joint_qpos]])

    def reset(self) -> None:
        """Everyone back to the ready pose (between points)."""
        mujoco.mj_resetDataKeyframe(self.model, self.data, self.model.key(READY_KEY).id)
        mujoco.mj_forward(self.model, self.data)
        self.diverged = False


class HumanoidRuntime:
    """A humanoid holding its ready pose (no learned controller yet): it moves only as PD control lets it."""

    def __init__(self, side: int, spec: PlayerSpec, planner: RacketPlanner, group: BodyGroup) -> None:
        self.side = side
        self.spec = spec
        self.physics = planner.physics
        self.group = group
        self.config = PlayerConfig(spec.handedness, spec.height_m)

    def reset(self) -> None:
        """The body keeps its state across points; the group resets it when asked."""

    def paddle(self, t: float) -> PaddleCommand:
        return self.group.paddle(self.side)

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        return self.group.body_poses(self.side)

    def qpos(self) -> np.ndarray:
        return self.group.qpos(self.side)

    def info(self) -> PlayerInfo:
        return PlayerInfo(
            "humanoid",
            self.spec.handedness,
            self.spec.height_m,
            BODY_NAMES,
            ("root", *joint_names(self.config)),
        )

    def can_replan(self, t: float) -> bool:
        return False

    def frames_ahead(self, t: float) -> int:
        return 1

    def plan_return(
        self, ball: BallState, target_xy, bounced, flight_time_range_s, max_speed, forehand
    ) -> bool:
        """No controller to play a stroke with."""
        return False

    def plan_serve(self, strike: BallState, target_xy: tuple[float, float]) -> bool:
        return False
