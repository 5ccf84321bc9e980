"""Humanoid players in a match: the body world stepped beside the ball world, paddles read from the hands.

A humanoid with a controller (sim_backend.skill.controller) plays strokes at the ball; with
`controller="none"` it holds its ready pose under PD control: it stands, is recorded and can be
baked, but does not strike the ball.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from sim_backend.ballistics.flight import BallState
from sim_backend.ballistics.planner import RacketPlanner
from sim_backend.io.recording import PlayerInfo
from sim_backend.players.floating import PaddleCommand
from sim_backend.settings import PlayerSpec
from sim_backend.skill.catalog import skill_words
from sim_backend.world.body_world import (
    FALL_PELVIS_Z_M,
    MAX_BODY_SPEED,
    PADDLE_SENSOR_WIDTH,
    READY_KEY,
    build_body_world,
)
from sim_backend.world.humanoid import BODY_NAMES, PlayerConfig, joint_names


class BodyGroup:
    """The body world of a match's humanoid players (one MjData), stepped at its own timestep."""

    def __init__(
        self, configs: Sequence[PlayerConfig], sides: Sequence[int], motors: Sequence[bool] | None = None
    ) -> None:
        """`motors[i]`: player i on torque motors (the whole-body controller) instead of PD actuators."""
        self.world = build_body_world(configs, sides=sides, motors=motors)
        self.model = self.world.model
        self.data = mujoco.MjData(self.model)
        mujoco.mj_resetDataKeyframe(self.model, self.data, self.model.key(READY_KEY).id)
        mujoco.mj_forward(self.model, self.data)  # the position and velocity stages `step` relies on
        self.dt_s = float(self.model.opt.timestep)
        self.index_of_side = {side: i for i, side in enumerate(sides)}
        self.diverged = False

    def step(self) -> None:
        """One body step with the controls written: mj_step2 from the position and velocity stages the
        last step (or the reset) left, then mj_step1 at the new state. So the controllers, the paddle
        sensors and the next step all read the new state from one pass of the model (the same result as
        mj_step, which would compute those stages again)."""
        mujoco.mj_step2(self.model, self.data)
        if not (np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))):
            self.diverged = True
        elif np.max(np.abs(self.data.qvel)) > MAX_BODY_SPEED:
            self.diverged = True  # on its way to NaN (a body crushed between the table and the floor)
        mujoco.mj_step1(self.model, self.data)

    def fallen(self) -> list[int]:
        """The sides whose humanoid has fallen (pelvis below FALL_PELVIS_Z_M)."""
        return [
            side
            for side, p in zip(self.world.sides, self.world.players, strict=True)
            if self.data.qpos[p.root_qpos.start + 2] < FALL_PELVIS_Z_M
        ]

    def paddle(self, side: int) -> PaddleCommand:
        """Pose and velocity of the paddle in the hand of the player on `side` (the body world's paddle sensors)."""
        i = self.index_of_side[side] * PADDLE_SENSOR_WIDTH
        d = self.data.sensordata[i : i + PADDLE_SENSOR_WIDTH]
        return PaddleCommand(tuple(d[0:3]), tuple(d[3:7]), tuple(d[7:10]), tuple(d[10:13]))

    def root_state(self, side: int) -> tuple[tuple, tuple]:
        """The pelvis's position and linear velocity (world frame) of the player on `side`."""
        p = self.world.players[self.index_of_side[side]]
        pos = self.data.qpos[p.root_qpos.start : p.root_qpos.start + 3]
        vel = self.data.qvel[p.root_qvel.start : p.root_qvel.start + 3]
        return tuple(pos), tuple(vel)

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
    """A humanoid: with a `SkillController` it plays strokes; without one it holds its ready pose."""

    def __init__(
        self, side: int, spec: PlayerSpec, planner: RacketPlanner, group: BodyGroup, controller=None
    ) -> None:
        self.side = side
        self.spec = spec
        self.physics = planner.physics
        self.group = group
        self.config = PlayerConfig(spec.handedness, spec.height_m)
        self.controller = controller
        self._fresh = True

    def reset(self) -> None:
        """The body keeps its state across points; the group resets it when asked. The controller
        takes up the body where it stands at its next tick."""
        self._fresh = True

    def _take_up(self, t: float) -> None:
        """After a reset, the controller starts from where the body stands."""
        if self._fresh:
            self.controller.reset(t, self.group.data)
            self._fresh = False

    def control(self, t: float) -> None:
        """Called before every body step: the controller writes its PD targets at its own rate."""
        if self.controller is None:
            return
        self._take_up(t)
        self.controller.act(t, self.group.data, self.group.paddle(self.side))

    def paddle(self, t: float) -> PaddleCommand:
        return self.group.paddle(self.side)

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        return self.group.body_poses(self.side)

    def state(self, t: float) -> tuple[tuple, tuple, tuple, tuple]:
        """Root (pelvis) position and velocity, paddle position and velocity: what a strategy sees of it."""
        pos, vel = self.group.root_state(self.side)
        c = self.group.paddle(self.side)
        return pos, vel, c.pos, c.vel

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
        """Before the chosen stroke's clip has started (a replan after the bounce sees the ball better)."""
        c = self.controller
        if c is None:
            return False
        if hasattr(c, "can_replan"):
            return c.can_replan(t)
        return c.choice is None or t < c.reference.current.t0_s

    def frames_ahead(self, t: float) -> int:
        return 1

    def missed_spin(self) -> str | None:
        """Where a directed shot asked a spin that the stroke playing now was not aimed to give: why (None:
        it was, none was asked, or a controller that does not aim for spin)."""
        c = self.controller
        seg = getattr(c, "segment", None)
        if not getattr(c, "spin", "") or seg is None or seg.choice is None or seg.spin:
            return None
        return f"no face of the {skill_words(seg.choice.skill)} gives it and lands"

    def played_skill(self) -> tuple[str | None, str | None]:
        """The skill of the stroke the controller plays now and, where it is not the one asked for, why
        (None, None: no stroke, or a controller that does not say)."""
        c = self.controller
        if hasattr(c, "played_skill"):
            return c.played_skill()
        choice = getattr(c, "choice", None)
        return (getattr(choice, "skill", None), None)

    def plan_return(
        self, ball: BallState, target_xy, bounced, flight_time_range_s, max_speed, forehand, skill=None,
        speed: str = "", arc_m: float = 0.0, spin: str = "",
    ) -> bool:  # fmt: skip
        """Pick and schedule a stroke (False: no controller, or no stroke reaches the ball). A directed shot's
        `speed` sets the whole-body controller's swing paces (its `speed`) and `arc_m` the clearance its aimed
        faces must give, `spin` the spin they must give (where one that lands does); the learned tracker plays
        its clips at their own pace and aim."""
        if self.controller is None:
            return False
        if hasattr(self.controller, "speed"):
            self.controller.speed, self.controller.arc_m, self.controller.spin = speed, arc_m, spin
        self._take_up(ball.t_s)
        return self.controller.plan(ball, bounced, target_xy, skill, ball.t_s)

    def toss_point(self, t: float, toss_height_m: float) -> tuple[float, float, float] | None:
        """Where to release the toss so that a serve stroke played from where the body stands meets it."""
        if self.controller is None:
            return None
        self._take_up(t)
        return self.controller.serve_toss(toss_height_m, self.group.paddle(self.side).pos)

    def plan_serve(self, strike: BallState, target_xy: tuple[float, float]) -> bool:
        """Serve: strike the tossed ball on its way down so that it bounces on the own court first."""
        if self.controller is None:
            return False
        self._take_up(strike.t_s)
        return self.controller.plan_serve(strike, target_xy)
