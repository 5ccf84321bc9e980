"""The body world: the players' humanoids on a floor, stepped at ~240 Hz (the ball lives elsewhere).

Player 0 stands at negative x facing +x, player 1 at positive x facing -x, both on y = 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from sim_backend.world.dimensions import FLOOR, NET, TABLE
from sim_backend.world.humanoid import (
    BODY_NAMES,
    FOOT_GEOMS,
    NUM_ACTUATED_DOF,
    ROOT_JOINT,
    PlayerConfig,
    add_humanoid,
    joint_names,
    ready_pose,
    ready_root_quat,
)
from sim_backend.world.paddle import BLADE_GEOM

# How far behind its end line each player's pelvis stands.
STANCE_BEHIND_END_LINE_M = 0.45
# The ready pose starts with the lowest foot point this far above the floor, so nothing starts in contact.
FOOT_CLEARANCE_M = 0.001
MAX_PLAYERS = 2
# Collision bits: bodies and the floor use bit 1; a blade (bit 2) collides only with what accepts bit 2.
PADDLE_CONTYPE = 2
READY_KEY = "ready"
# A humanoid whose pelvis is lower than this has fallen (the ready stance has it at 0.92 m; the deepest
# stroke crouch in the library at 0.82 m).
FALL_PELVIS_Z_M = 0.55
# Any joint or root velocity above this (rad/s or m/s) is a diverging body, not a motion.
MAX_BODY_SPEED = 500.0
# Per player, in sensordata: paddle position (3), quaternion (4), linear and angular velocity (3 + 3), world frame.
PADDLE_SENSORS = (
    mujoco.mjtSensor.mjSENS_FRAMEPOS,
    mujoco.mjtSensor.mjSENS_FRAMEQUAT,
    mujoco.mjtSensor.mjSENS_FRAMELINVEL,
    mujoco.mjtSensor.mjSENS_FRAMEANGVEL,
)
PADDLE_SENSOR_WIDTH = 13


def player_prefix(index: int) -> str:
    """The name prefix of player `index`: 'p0_', 'p1_'."""
    return f"p{index}_"


def stance_x_m(index: int) -> float:
    """The x of player `index`'s pelvis in the ready stance."""
    x = TABLE.half_length_m + STANCE_BEHIND_END_LINE_M
    return -x if index == 0 else x


def facing_yaw_rad(index: int) -> float:
    """Heading of player `index`: 0 (facing +x) for player 0, pi for player 1."""
    return 0.0 if index == 0 else math.pi


@dataclass(frozen=True)
class PlayerIndex:
    """Where one player lives in the model's arrays (all in `joint_names(config)` order)."""

    config: PlayerConfig
    prefix: str
    root_qpos: slice  # 7: position, then (w, x, y, z) quaternion
    joint_qpos: slice  # 31 hinge angles
    root_qvel: slice  # 6: linear (world), then angular (local) velocity
    joint_qvel: slice  # 31
    actuator_ids: np.ndarray  # (31,)
    body_ids: np.ndarray  # (15,) in BODY_NAMES order
    foot_geom_ids: np.ndarray  # (2,) right, left
    paddle_site_id: int


@dataclass(frozen=True)
class BodyWorld:
    """A compiled body world plus the index arrays of each player."""

    model: mujoco.MjModel
    spec: mujoco.MjSpec
    players: tuple[PlayerIndex, ...]
    sides: tuple[int, ...] = (0, 1)
    motors: tuple[bool, ...] = (False, False)

    def ready_qpos(self) -> np.ndarray:
        """(nq,) qpos with every player in the ready pose on its side, feet flat just above the floor."""
        data = mujoco.MjData(self.model)
        qpos = self.model.qpos0.copy()
        for side, p in zip(self.sides, self.players, strict=True):
            qpos[p.root_qpos] = [stance_x_m(side), 0.0, 1.0, *ready_root_quat(facing_yaw_rad(side))]
            qpos[p.joint_qpos] = ready_pose(p.config)
        data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, data)
        for p in self.players:
            lowest = min(_lowest_point_z(self.model, data, g) for g in p.foot_geom_ids)
            qpos[p.root_qpos.start + 2] += FOOT_CLEARANCE_M - lowest
        return qpos

    def ready_ctrl(self) -> np.ndarray:
        """(nu,) PD targets holding every player in the ready pose (zero torque for a player on motors)."""
        ctrl = np.zeros(self.model.nu)
        for p, motors in zip(self.players, self.motors, strict=False):
            if not motors:
                ctrl[p.actuator_ids] = ready_pose(p.config)
        return ctrl


def _add_solid_table(spec: mujoco.MjSpec) -> None:
    """The table top, the net and its posts as solid boxes: a body that leans or falls onto the table
    rests on it instead of passing through, and so does the blade (the ball world has its own, exact,
    table and net)."""
    grey = [0.2, 0.3, 0.45, 1.0]
    half_top = TABLE.top_thickness_m / 2
    spec.worldbody.add_geom(
        name="table_solid", type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[TABLE.half_length_m, TABLE.half_width_m, half_top],
        pos=[0.0, 0.0, TABLE.surface_z_m - half_top], rgba=grey, conaffinity=1 | PADDLE_CONTYPE,
    )  # fmt: skip
    net_half = NET.length_m(TABLE) / 2
    spec.worldbody.add_geom(
        name="net_solid", type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[NET.thickness_m / 2, net_half, NET.height_m / 2],
        pos=[0.0, 0.0, TABLE.surface_z_m + NET.height_m / 2], rgba=[0.9, 0.9, 0.9, 0.6],
        conaffinity=1 | PADDLE_CONTYPE,
    )  # fmt: skip
    for sign in (-1.0, 1.0):
        spec.worldbody.add_geom(
            name=f"net_post_{'l' if sign < 0 else 'r'}", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[NET.post_radius_m, NET.height_m / 2, 0.0],
            pos=[0.0, sign * net_half, TABLE.surface_z_m + NET.height_m / 2], rgba=grey,
        )  # fmt: skip


def _lowest_point_z(model: mujoco.MjModel, data: mujoco.MjData, box_geom_id: int) -> float:
    """The lowest z of a box geom's eight corners."""
    half = model.geom_size[box_geom_id]
    rot = data.geom_xmat[box_geom_id].reshape(3, 3)
    # The lowest corner takes, on each box axis, the sign that points down.
    return float(data.geom_xpos[box_geom_id, 2] - np.abs(rot[2]) @ half)


def _index_player(model: mujoco.MjModel, config: PlayerConfig, prefix: str) -> PlayerIndex:
    def obj_id(kind: mujoco.mjtObj, name: str) -> int:
        i = mujoco.mj_name2id(model, kind, f"{prefix}{name}")
        if i < 0:
            raise KeyError(f"{prefix}{name} not in model")
        return i

    names = joint_names(config)
    root = obj_id(mujoco.mjtObj.mjOBJ_JOINT, ROOT_JOINT)
    joints = [obj_id(mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
    qadr = model.jnt_qposadr[joints]
    vadr = model.jnt_dofadr[joints]
    q0, v0 = int(qadr[0]), int(vadr[0])
    # A player's hinges follow its free joint contiguously (tree order), which makes slices valid.
    if not (
        np.array_equal(qadr, np.arange(q0, q0 + NUM_ACTUATED_DOF))
        and np.array_equal(vadr, np.arange(v0, v0 + NUM_ACTUATED_DOF))
    ):
        raise RuntimeError(f"{prefix} hinges are not contiguous in qpos/qvel")
    ra, rv = int(model.jnt_qposadr[root]), int(model.jnt_dofadr[root])
    return PlayerIndex(
        config=config,
        prefix=prefix,
        root_qpos=slice(ra, ra + 7),
        joint_qpos=slice(q0, q0 + NUM_ACTUATED_DOF),
        root_qvel=slice(rv, rv + 6),
        joint_qvel=slice(v0, v0 + NUM_ACTUATED_DOF),
        actuator_ids=np.array([obj_id(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in names], dtype=np.int64),
        body_ids=np.array([obj_id(mujoco.mjtObj.mjOBJ_BODY, n) for n in BODY_NAMES], dtype=np.int64),
        foot_geom_ids=np.array([obj_id(mujoco.mjtObj.mjOBJ_GEOM, n) for n in FOOT_GEOMS], dtype=np.int64),
        paddle_site_id=obj_id(mujoco.mjtObj.mjOBJ_SITE, "paddle"),
    )


def build_body_world(
    players: Sequence[PlayerConfig],
    timestep_s: float = 1 / 240,
    sides: Sequence[int] | None = None,
    motors: Sequence[bool] | None = None,
) -> BodyWorld:
    """Compile a floor and one humanoid per config, with the keyframe READY_KEY.

    Player i stands on side `sides[i]` (default i) and is named with that side's prefix, so a match
    of a humanoid against a floating paddle keeps the humanoid's names and stance of its side.
    `motors[i]`: player i's joints are driven by torque motors instead of PD position actuators.
    """
    if not 1 <= len(players) <= MAX_PLAYERS:
        raise ValueError(f"players must hold 1 to {MAX_PLAYERS} configs, got {len(players)}")
    sides = tuple(range(len(players))) if sides is None else tuple(sides)
    if len(sides) != len(players) or len(set(sides)) != len(sides) or not set(sides) <= {0, 1}:
        raise ValueError(f"sides must give each player a different side 0 or 1, got {list(sides)}")
    spec = mujoco.MjSpec()
    spec.modelname = "body_world"
    spec.compiler.degree = False
    opt = spec.option
    opt.timestep = timestep_s
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # Standing and stepping need few solver iterations; more only cost time.
    opt.iterations = 20
    opt.ls_iterations = 10
    opt.noslip_iterations = 0
    # A diverged body must stay visibly diverged (NaN) for the env to void the point and reset it,
    # not be put back at qpos0 silently by MuJoCo.
    opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[FLOOR.length_m / 2, FLOOR.width_m / 2, 0.1],
        rgba=[0.35, 0.38, 0.42, 1.0],
    )
    _add_solid_table(spec)
    motors = tuple(bool(m) for m in motors) if motors is not None else (False,) * len(players)
    if len(motors) != len(players):
        raise ValueError(f"motors must give one flag per player, got {list(motors)}")
    for side, config, on_motors in zip(sides, players, motors, strict=True):
        yaw = facing_yaw_rad(side)
        add_humanoid(
            spec,
            config,
            player_prefix(side),
            pos=(stance_x_m(side), 0.0, 1.0),
            quat=(math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)),
            motors=on_motors,
        )
        # The blade meets the solid table (a stroke can't go through it) but never its own body.
        spec.geom(f"{player_prefix(side)}{BLADE_GEOM}").contype = PADDLE_CONTYPE
    for side in sides:
        site = f"{player_prefix(side)}paddle"
        for kind in PADDLE_SENSORS:
            spec.add_sensor(
                name=f"{player_prefix(side)}paddle_{kind.name.removeprefix('mjSENS_FRAME').lower()}",
                type=kind,
                objtype=mujoco.mjtObj.mjOBJ_SITE,
                objname=site,
            )
    model = spec.compile()
    indices = tuple(
        _index_player(model, c, player_prefix(side)) for side, c in zip(sides, players, strict=True)
    )
    # The keyframe needs the compiled model's forward kinematics; adding it renumbers nothing.
    draft = BodyWorld(model=model, spec=spec, players=indices, sides=sides, motors=motors)
    spec.add_key(name=READY_KEY, qpos=draft.ready_qpos(), ctrl=draft.ready_ctrl())
    return BodyWorld(model=spec.compile(), spec=spec, players=indices, sides=sides, motors=motors)
