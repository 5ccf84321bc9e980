"""A person's paddle poses as they happen: the latest pose given, paced to the wall clock.

Live play (sim_backend.match.live) runs the match while a person moves: the mouse in Blender's viewport
(addon/live.py), a VR controller. `LivePoses` is the person player's pose source, like a pose file's
`PoseTrack`: `at(t)` is the latest pose put, and it holds the simulation back to real time, so a
simulation that runs faster than real time plays at the person's pace (one that runs slower falls
behind; `lag_s` says by how much). Imports no MuJoCo: the add-on's interface reads `pose_on_plane` here.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

from sim_backend.io.poses import CEILING_M, PoseError
from sim_backend.world import quat as Q
from sim_backend.world.dimensions import FLOOR, PADDLE, TABLE

Vec = tuple[float, float, float]
Quat = tuple[float, float, float, float]

# Where a live person's paddle starts and the plane the mouse moves it on: this far behind their end line.
LIVE_DEPTH_M = 0.35
LIVE_HEIGHT_M = 0.25  # the start pose above the table top


def facing_quat(side: int, tilt_rad: float = 0.0, yaw_rad: float = 0.0) -> Quat:
    """The paddle's rotation whose forehand face (local +z) points at the net from `side` (0: at -x), the
    face tilted up by `tilt_rad` (closed < 0 < open) and turned by `yaw_rad` about the vertical (to the
    person's left > 0)."""
    # Local z onto the face's normal: a turn about y by (90 deg - tilt) puts z at (cos tilt, 0, sin tilt),
    # then a turn about z by yaw (and by 180 deg for side 1).
    about_y = Q.from_axis_angle((0.0, 1.0, 0.0), math.pi / 2 - tilt_rad)
    about_z = Q.from_axis_angle((0.0, 0.0, 1.0), yaw_rad + (math.pi if side == 1 else 0.0))
    return Q.mul(about_z, about_y)


def start_pose(side: int) -> tuple[Vec, Quat]:
    """A live person's first pose: `LIVE_DEPTH_M` behind their end line, on the centre line, facing the net."""
    sign = -1.0 if side == 0 else 1.0
    return (sign * (TABLE.half_length_m + LIVE_DEPTH_M), 0.0, TABLE.surface_z_m + LIVE_HEIGHT_M), facing_quat(
        side
    )


def pose_on_plane(origin: Vec, direction: Vec, side: int, depth_m: float = LIVE_DEPTH_M, tilt_rad: float = 0.0,
                  yaw_rad: float = 0.0) -> tuple[Vec, Quat] | None:  # fmt: skip
    """The paddle's pose where the ray `origin` + s `direction` (s > 0; a mouse's ray into the scene) meets
    the vertical plane `depth_m` behind `side`'s end line, facing the net (`facing_quat`), kept inside the
    arena; None when the ray runs parallel to the plane or away from it."""
    sign = -1.0 if side == 0 else 1.0
    x_plane = sign * (TABLE.half_length_m + depth_m)
    if abs(direction[0]) < 1e-9:
        return None
    s = (x_plane - origin[0]) / direction[0]
    if s <= 0.0:
        return None
    y = origin[1] + s * direction[1]
    z = origin[2] + s * direction[2]
    half_y = FLOOR.width_m / 2 - 0.05
    pos = (x_plane, min(max(y, -half_y), half_y), min(max(z, 0.05), CEILING_M - 0.05))
    return pos, facing_quat(side, tilt_rad, yaw_rad)


# A VR controller held as a shakehand paddle: from the palm's centre (OpenXR's grip pose) to the blade's
# centre along the handle: half the handle and the blade's radius.
GRIP_TO_BLADE_M = PADDLE.handle_length_m / 2 + PADDLE.blade_radius_m
# The paddle frame's axes (handle to tip, side, forehand face) in the grip frame of each hand. OpenXR's grip
# space: -Z along the closed hand's tube from the little finger to the thumb (where the blade sticks out), +X
# normal to the palm, into it for the right hand and away from it for the left; a shakehand grip's forehand
# face is on the palm's side.
_GRIP_TO_PADDLE = {
    "right": Q.from_matrix_columns((0.0, 0.0, -1.0), (0.0, -1.0, 0.0), (-1.0, 0.0, 0.0)),
    "left": Q.from_matrix_columns((0.0, 0.0, -1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0)),
}


def controller_paddle(location: Vec, rotation: Quat, hand: str = "right") -> tuple[Vec, Quat]:
    """The paddle's pose held in a VR controller whose grip pose (world; Blender's
    `XrSessionState.controller_grip_location_get` / `..._rotation_get`) is `location`, `rotation` (w, x, y, z)."""
    q = Q.mul(tuple(float(c) for c in rotation), _GRIP_TO_PADDLE[hand])
    tip = Q.rotate(q, (GRIP_TO_BLADE_M, 0.0, 0.0))
    return (float(location[0]) + tip[0], float(location[1]) + tip[1], float(location[2]) + tip[2]), q


def checked_pose(pos, quat) -> tuple[Vec, Quat]:
    """A live pose as numbers: finite, inside the arena, the quaternion normalised (PoseError names what is wrong)."""
    values = [float(v) for v in (*pos, *quat)]
    if len(values) != 7 or not all(math.isfinite(v) for v in values):
        raise PoseError(
            f"a live pose needs 3 finite coordinates and a finite quaternion, got {pos!r} {quat!r}"
        )
    x, y, z, *q = values
    if not (abs(x) <= FLOOR.length_m / 2 and abs(y) <= FLOOR.width_m / 2 and 0.0 <= z <= CEILING_M):
        raise PoseError(f"a live pose at ({x:g}, {y:g}, {z:g}) m is outside the arena")
    norm = math.sqrt(sum(c * c for c in q))
    if norm < 1e-6:
        raise PoseError("a live pose's quaternion is zero")
    return (x, y, z), tuple(c / norm for c in q)


class LivePoses:
    """The latest pose a person gave (`put`), as a pose source of the person player (`at`), paced to `clock`."""

    def __init__(self, pos: Vec, quat: Quat, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:  # fmt: skip
        self._lock = threading.Lock()
        self._pose = checked_pose(pos, quat)
        self.clock = clock
        self.sleep = sleep
        self._t0: float | None = None  # the wall clock at simulated time 0
        self.poses_put = 0

    def put(self, pos: Vec, quat: Quat) -> None:
        """The person's paddle is here now (world frame; the blade's forehand face along local +z)."""
        pose = checked_pose(pos, quat)
        with self._lock:
            self._pose = pose
            self.poses_put += 1

    def at(self, t: float) -> tuple[Vec, Quat]:
        """The latest pose, once the wall clock has reached simulated time `t` (the first call starts it)."""
        now = self.clock()
        if self._t0 is None:
            self._t0 = now - t
        wait = self._t0 + t - now
        if wait > 0.0:
            self.sleep(wait)
        with self._lock:
            return self._pose

    def lag_s(self, t: float) -> float:
        """How far simulated time `t` is behind the wall clock (0 or less: on time)."""
        return 0.0 if self._t0 is None else self.clock() - (self._t0 + t)
