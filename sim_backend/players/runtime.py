"""Players as the match runner sees them: something that holds a paddle, and maybe a body.

`floating`: a paddle with no body, driven by the analytic racket planner. `humanoid`: the simulated
humanoid of sim_backend.world.humanoid, played by its controller. `person`: a paddle following a
person's poses (sim_backend.players.person).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from sim_backend.ballistics.flight import BallState
from sim_backend.ballistics.planner import RacketPlanner
from sim_backend.io.poses import load_poses
from sim_backend.io.recording import PlayerInfo
from sim_backend.players.floating import FloatingPaddlePlayer, PaddleCommand
from sim_backend.players.humanoid import BodyGroup, HumanoidRuntime
from sim_backend.players.limits import LIMIT_PROFILES
from sim_backend.players.person import PersonRuntime
from sim_backend.settings import LIVE_POSES, WBC_CONTROLLER, PlayerSpec
from sim_backend.skill.catalog import SKILL_STYLES
from sim_backend.world.humanoid import PlayerConfig
from sim_backend.world.physics import BallPhysics


class PlayerRuntime(Protocol):
    physics: BallPhysics

    def reset(self) -> None: ...
    def control(self, t: float) -> None: ...
    def paddle(self, t: float) -> PaddleCommand: ...
    def body_poses(self) -> tuple[np.ndarray, np.ndarray]: ...
    def state(self, t: float) -> tuple[tuple, tuple, tuple, tuple]: ...
    def qpos(self) -> np.ndarray: ...
    def info(self) -> PlayerInfo: ...
    def can_replan(self, t: float) -> bool: ...
    def frames_ahead(self, t: float) -> int: ...
    def plan_return(
        self, ball: BallState, target_xy, bounced, flight_time_range_s, max_speed, forehand, skill=None,
        speed: str = "", arc_m: float = 0.0, spin: str = "",
    ) -> bool: ...  # fmt: skip
    def plan_serve(self, strike: BallState, target_xy: tuple[float, float]) -> bool: ...
    def toss_point(self, t: float, toss_height_m: float) -> tuple[float, float, float] | None: ...


class FloatingRuntime:
    """A floating paddle following the planner's strokes."""

    def __init__(
        self, index: int, spec: PlayerSpec, planner: RacketPlanner, rng: np.random.Generator
    ) -> None:
        self.spec = spec
        self.planner = planner
        self.physics = planner.physics
        self.player = FloatingPaddlePlayer(
            index,
            planner,
            rng=rng,
            normal_noise_rad=spec.normal_noise_rad,
            speed_noise=spec.speed_noise,
            limits=LIMIT_PROFILES[spec.limits],
        )

    def reset(self) -> None:
        self.player.reset()

    def control(self, t: float) -> None:
        """Nothing to do between frames: the paddle follows its planned swing."""

    def paddle(self, t: float) -> PaddleCommand:
        return self.player.command(t)

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros((0, 3)), np.zeros((0, 4))

    def state(self, t: float) -> tuple[tuple, tuple, tuple, tuple]:
        """Body centre (on the floor) and paddle, positions and velocities: what a strategy sees of it."""
        pos, vel = self.player.body_state(t)
        c = self.player.command(t)
        return pos, vel, c.pos, c.vel

    def qpos(self) -> np.ndarray:
        return np.zeros(0)

    def info(self) -> PlayerInfo:
        return PlayerInfo("floating", self.spec.handedness, self.spec.height_m)

    def can_replan(self, t: float) -> bool:
        return not self.player.swinging(t)

    def frames_ahead(self, t: float) -> int:
        """How many frames the ball world may run before this paddle needs writing again.

        Around a contact (0.1 s before to 0.02 s after) every frame, so the swing is exact; while the
        paddle moves otherwise two; at rest four.
        """
        plan = self.player.plan
        if plan is not None and plan.t_hit_s - 0.1 < t < plan.t_hit_s + 0.02:
            return 1
        segments = self.player.segments
        return 2 if segments and t < segments[-1].t1 else 4

    def plan_return(
        self, ball, target_xy, bounced, flight_time_range_s, max_speed, forehand, skill=None,
        speed: str = "", arc_m: float = 0.0, spin: str = "",
    ) -> bool:  # fmt: skip
        plan = self.player.plan_and_follow(ball, target_xy, bounced, flight_time_range_s, max_speed, forehand,
                                           min_net_clearance_m=arc_m or None, spin=spin)  # fmt: skip
        if plan is None and flight_time_range_s is not None and speed:
            # No flight of the slower part clears the net and lands: the stroke's fastest instead.
            style = SKILL_STYLES.get(skill) if skill else None
            if style is not None:
                plan = self.player.plan_and_follow(ball, target_xy, bounced, style.flight_time_range_s, max_speed,
                                                   forehand, min_net_clearance_m=arc_m or None, spin=spin)  # fmt: skip
        return plan is not None

    def toss_point(self, t: float, toss_height_m: float) -> None:
        """A floating paddle strikes wherever the ball is tossed."""
        return None

    def plan_serve(self, strike: BallState, target_xy: tuple[float, float]) -> bool:
        plan = self.planner.plan_serve(strike, self.player.player, target_xy)
        if plan is None:
            return False
        self.player.follow(plan, strike.t_s - 0.25, forehand=True)
        return True


def make_players(
    specs, planner: RacketPlanner, rng: np.random.Generator, tracks: dict | None = None
) -> tuple[list[PlayerRuntime], object]:
    """Runtimes for the two players of a match, and the body group of its humanoids (None if none).

    Each floating player draws its imprecision from its own stream of `rng`. A person plays the pose
    source `tracks[i]` where given (live poses), else its pose file.
    """
    humanoid_sides = [i for i, spec in enumerate(specs) if spec.kind == "humanoid"]
    group = None
    if humanoid_sides:
        group = BodyGroup(
            [PlayerConfig(specs[i].handedness, specs[i].height_m) for i in humanoid_sides],
            humanoid_sides,
            motors=[specs[i].controller == WBC_CONTROLLER for i in humanoid_sides],
        )
    out: list[PlayerRuntime] = []
    libraries: dict[PlayerConfig, object] = {}  # one stroke library per body, shared by its players
    for i, spec in enumerate(specs):
        stream = np.random.default_rng(rng.integers(2**63))
        if spec.kind == "floating":
            out.append(FloatingRuntime(i, spec, planner, stream))
        elif spec.kind == "person":
            track = (tracks or {}).get(i)
            if track is None and spec.poses == LIVE_POSES:
                raise ValueError(
                    f"player {i}: a live person's poses need a live source (sim_backend.match.live)"
                )
            out.append(
                PersonRuntime(i, spec, planner, track if track is not None else load_poses(spec.poses))
            )
        else:
            if spec.controller == "none":
                controller = None
            elif spec.controller == WBC_CONTROLLER:
                controller = _whole_body_player(spec, i, planner, group, libraries)
            else:
                controller = _skill_controller(spec, i, planner, group, libraries)
            out.append(HumanoidRuntime(i, spec, planner, group, controller))
    return out, group


def _skill_controller(spec: PlayerSpec, side: int, planner: RacketPlanner, group, libraries: dict):
    """The stroke-playing controller of the humanoid on `side` (its bundle and the stroke library)."""
    from sim_backend.skill.controller import SkillController
    from sim_backend.skill.loaders import load_ball_control, load_controller, load_mixer
    from sim_backend.world.body_world import facing_yaw_rad

    config = PlayerConfig(spec.handedness, spec.height_m)
    policy = load_controller(spec.controller or None)
    library = _library(config, libraries)
    index = group.world.players[group.index_of_side[side]]
    mixer = load_mixer(spec.controller or None)
    controller = SkillController(
        policy, library, planner.physics, side, index, facing_yaw_rad(side), mixer=mixer
    )
    controller.ball_policy = load_ball_control(spec.controller or None)
    return controller


def _library(config: PlayerConfig, libraries: dict):
    from sim_backend.skill.reference import StrokeLibrary

    if config not in libraries:
        libraries[config] = StrokeLibrary.load(config=config)
    return libraries[config]


def _whole_body_player(spec: PlayerSpec, side: int, planner: RacketPlanner, group, libraries: dict):
    """The whole-body controller's player for the humanoid on `side` (sim_backend.wbc.player)."""
    from sim_backend.wbc.player import WholeBodyPlayer
    from sim_backend.world.body_world import facing_yaw_rad

    config = PlayerConfig(spec.handedness, spec.height_m)
    index = group.world.players[group.index_of_side[side]]
    return WholeBodyPlayer(
        group.model, index, _library(config, libraries), planner.physics, side, facing_yaw_rad(side)
    )
