"""The person player: a simulated paddle that follows a person's poses (a file, a keyed Blender object).

As the paper moves its VR paddle: at every write of the paddles into the ball world (each frame, or
each body step when humanoids play), the paddle keeps its simulated pose q_sim and is given the velocity
(q_user − q_sim) / Δt, linear and angular, where q_user is the person's pose at the end of the step.
The ball world integrates that velocity through the step, so the paddle is where the person's is at
every write, moves continuously in between, and its contacts are physical: the ball world's speculative
contacts see the paddle's velocity and a fast swing meets the ball instead of jumping past it (the
no-tunnelling guarantee of docs/physics.md). The person has no strategy and plans nothing.
"""

from __future__ import annotations

import numpy as np

from sim_backend.ballistics.planner import RacketPlanner, side_sign
from sim_backend.io.poses import PoseTrack
from sim_backend.io.recording import PlayerInfo
from sim_backend.players.floating import PaddleCommand
from sim_backend.settings import PlayerSpec
from sim_backend.world import quat
from sim_backend.world.dimensions import TABLE

# Where a person's serve is tossed from (x behind their end line, on the centre line, 14 cm above the
# table), every serve: a fixed spot a choreography can aim at. The toss starts 0.4 s into the point.
PERSON_TOSS_BEHIND_M = 0.12
PERSON_TOSS_ABOVE_M = 0.14


class PersonRuntime:
    """One person's paddle in the ball world (world paddle `index`), driven by a PoseTrack."""

    def __init__(self, index: int, spec: PlayerSpec, planner: RacketPlanner, track: PoseTrack) -> None:
        self.index = index
        self.spec = spec
        self.physics = planner.physics
        self.track = track
        self.world = None
        self.step_s = 0.0
        self._placed = False
        self._cache: tuple[float, PaddleCommand] | None = None

    def attach(self, world, step_s: float) -> None:
        """The ball world this paddle lives in and the interval between its writes (seconds)."""
        self.world = world
        self.step_s = step_s

    def reset(self) -> None:
        """A new point: the paddle is put at the person's pose at the next write (the only jump)."""
        self._placed = False
        self._cache = None

    def control(self, t: float) -> None:
        """Nothing between writes: the paddle coasts at the velocity it was given."""

    def paddle(self, t: float) -> PaddleCommand:
        """The paddle's simulated pose now and the velocity that takes it to the person's pose at t + Δt."""
        if self._cache is not None and self._cache[0] == t:
            return self._cache[1]
        if self.world is None:
            raise RuntimeError("a person's paddle needs attach(world, step_s) before it can move")
        if self._placed:
            pos_now, quat_now = self.world.paddle_pose(self.index)
            pos = (float(pos_now[0, 0]), float(pos_now[0, 1]), float(pos_now[0, 2]))
            rot = tuple(float(c) for c in quat_now[0])
        else:
            pos, rot = self.track.at(t)
            self._placed = True
        goal_pos, goal_rot = self.track.at(t + self.step_s)
        dt = self.step_s
        vel = ((goal_pos[0] - pos[0]) / dt, (goal_pos[1] - pos[1]) / dt, (goal_pos[2] - pos[2]) / dt)
        axis, angle = quat.relative_axis_angle(rot, goal_rot)
        rate = angle / dt
        cmd = PaddleCommand(pos, rot, vel, (axis[0] * rate, axis[1] * rate, axis[2] * rate))
        self._cache = (t, cmd)
        return cmd

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros((0, 3)), np.zeros((0, 4))

    def state(self, t: float) -> tuple[tuple, tuple, tuple, tuple]:
        """What a strategy sees: the body's centre on the floor under the paddle, and the paddle."""
        c = self.paddle(t)
        return (c.pos[0], c.pos[1], 0.0), (c.vel[0], c.vel[1], 0.0), c.pos, c.vel

    def qpos(self) -> np.ndarray:
        return np.zeros(0)

    def info(self) -> PlayerInfo:
        return PlayerInfo("person", self.spec.handedness, self.spec.height_m)

    def can_replan(self, t: float) -> bool:
        return False

    def frames_ahead(self, t: float) -> int:
        """Every frame: the paddle's velocity is set anew at each write."""
        return 1

    def plan_return(
        self,
        ball,
        target_xy,
        bounced,
        flight_time_range_s,
        max_speed,
        forehand,
        skill=None,
        speed="",
        arc_m=0.0,
        spin="",
    ) -> bool:
        return False

    def plan_serve(self, strike, target_xy: tuple[float, float]) -> bool:
        """The person serves by swinging at the toss: nothing to plan."""
        return False

    def toss_point(self, t: float, toss_height_m: float) -> tuple[float, float, float]:
        """The fixed spot a person's serve is tossed from (PERSON_TOSS_BEHIND_M, PERSON_TOSS_ABOVE_M)."""
        x = side_sign(self.index) * (TABLE.half_length_m + PERSON_TOSS_BEHIND_M)
        return (x, 0.0, TABLE.surface_z_m + PERSON_TOSS_ABOVE_M)
