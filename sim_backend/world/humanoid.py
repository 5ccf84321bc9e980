"""The player's body: an ASE/AMP-style humanoid (15 bodies, 31 actuated hinges) built with MjSpec.

Body frames at the zero pose: x forward, y to the player's left, z up; the arms hang at the sides,
palms toward the thighs, thumbs forward. Every hinge turns about its own body's x, y or z axis, so
the mirror image across the sagittal plane (y -> -y) negates x and z hinges and keeps y hinges.
Every body, joint, actuator, geom and site name starts with the player prefix (e.g. `p0_pelvis`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from types import MappingProxyType

import mujoco
import numpy as np

from sim_backend.world.dimensions import PADDLE
from sim_backend.world.paddle import add_paddle

BODY_NAMES: tuple[str, ...] = (
    "pelvis",
    "torso",
    "head",
    "right_upper_arm",
    "right_lower_arm",
    "right_hand",
    "left_upper_arm",
    "left_lower_arm",
    "left_hand",
    "right_thigh",
    "right_shin",
    "right_foot",
    "left_thigh",
    "left_shin",
    "left_foot",
)
HANDEDNESS: tuple[str, ...] = ("right", "left")
NUM_ACTUATED_DOF = 31
ROOT_JOINT = "root"
FOOT_GEOMS: tuple[str, ...] = ("right_foot", "left_foot")
HEAD_GEOM = "head"

# Lengths below are ASE's, for its 1.611 m humanoid (sole to head top, zero pose); a player is that
# body scaled uniformly to PlayerConfig.height_m.
_THIGH_M = 0.421546
_SHIN_M = 0.409870
_ANKLE_ABOVE_SOLE_M = 0.05
_HIP_TO_HEAD_TOP_M = 0.236151 + 0.223894 + 0.175 + 0.095
BASE_HEIGHT_M = _THIGH_M + _SHIN_M + _ANKLE_ABOVE_SOLE_M + _HIP_TO_HEAD_TOP_M
MIN_HEIGHT_M = 1.4
MAX_HEIGHT_M = 2.1
# ASE's gains hold at this height; other heights scale them so the body keeps its strength per weight.
REFERENCE_HEIGHT_M = 1.75

# Shakehand grip: the blade's long axis leans this far from the forearm axis toward the thumb.
GRIP_TILT_RAD = math.radians(45.0)
# The handle's centre sits this far from the hand sphere's centre toward the palm (base units).
_PALM_OFFSET_M = 0.02
_HAND_SPHERE_Z_M = -0.048947


@dataclass(frozen=True)
class PlayerConfig:
    """Who the player is: the hand that holds the paddle and the standing height (sole to head top)."""

    handedness: str = "right"
    height_m: float = REFERENCE_HEIGHT_M

    def __post_init__(self) -> None:
        if not isinstance(self.handedness, str) or self.handedness not in HANDEDNESS:
            raise ValueError(f"handedness must be one of {HANDEDNESS}, got {self.handedness!r}")
        h = self.height_m
        # The chained comparison is False for NaN, so NaN is refused too.
        if isinstance(h, bool) or not isinstance(h, int | float) or not MIN_HEIGHT_M <= h <= MAX_HEIGHT_M:
            raise ValueError(f"height_m must be a number in [{MIN_HEIGHT_M}, {MAX_HEIGHT_M}] m, got {h!r}")

    @property
    def scale(self) -> float:
        """Uniform geometric scale relative to ASE's 1.611 m humanoid."""
        return self.height_m / BASE_HEIGHT_M

    def mirrored(self) -> PlayerConfig:
        """The same player holding the paddle in the other hand."""
        return replace(self, handedness="left" if self.handedness == "right" else "right")


@dataclass(frozen=True)
class PdGains:
    """Position-actuator gains, torque limit and rotor armature of one joint group."""

    kp_nm_per_rad: float
    kv_nms_per_rad: float
    force_limit_nm: float
    armature_kgm2: float

    def scaled(self, height_m: float) -> PdGains:
        """Froude scaling from REFERENCE_HEIGHT_M: torques go as m g L ~ L^4, time as sqrt(L)."""
        f = height_m / REFERENCE_HEIGHT_M
        return PdGains(
            self.kp_nm_per_rad * f**4,
            self.kv_nms_per_rad * f**4.5,
            self.force_limit_nm * f**4,
            self.armature_kgm2 * f**5,
        )


# ASE's PD gains and armatures; force limits are ASE's motor gears (its torque limits), the wrist's
# is the neck's (same gains).
PD_GAINS: Mapping[str, PdGains] = MappingProxyType(
    {
        "abdomen": PdGains(1000.0, 100.0, 200.0, 0.02),
        "neck": PdGains(100.0, 10.0, 50.0, 0.01),
        "shoulder": PdGains(400.0, 40.0, 100.0, 0.02),
        "elbow": PdGains(300.0, 30.0, 70.0, 0.01),
        "wrist": PdGains(100.0, 10.0, 50.0, 0.01),
        "hip": PdGains(500.0, 50.0, 200.0, 0.02),
        "knee": PdGains(500.0, 50.0, 150.0, 0.02),
        "ankle": PdGains(400.0, 40.0, 90.0, 0.01),
    }
)


@dataclass(frozen=True)
class _Joint:
    name: str
    axis: int  # 0, 1, 2: the body's x, y, z
    range_deg: tuple[float, float]

    @property
    def group(self) -> str:
        """The gain group: the name without side and axis (right_hip_x -> hip)."""
        stem = self.name.removeprefix("right_").removeprefix("left_")
        return stem[:-2] if stem.endswith(("_x", "_y", "_z")) else stem


@dataclass(frozen=True)
class _Geom:
    name: str
    kind: mujoco.mjtGeom
    size: tuple[float, ...]
    density_kgpm3: float
    pos: tuple[float, ...] = (0.0, 0.0, 0.0)
    fromto: tuple[float, ...] | None = None


@dataclass(frozen=True)
class _Body:
    name: str
    parent: str
    pos: tuple[float, ...]
    joints: tuple[_Joint, ...]
    geoms: tuple[_Geom, ...]


_SPHERE, _CAPSULE, _BOX = (
    mujoco.mjtGeom.mjGEOM_SPHERE,
    mujoco.mjtGeom.mjGEOM_CAPSULE,
    mujoco.mjtGeom.mjGEOM_BOX,
)


def _xyz(stem: str, rx: tuple[float, float], ry: tuple[float, float], rz: tuple[float, float]) -> tuple:
    return (_Joint(f"{stem}_x", 0, rx), _Joint(f"{stem}_y", 1, ry), _Joint(f"{stem}_z", 2, rz))


def _sphere(name: str, radius: float, z: float, density: float) -> _Geom:
    return _Geom(name, _SPHERE, (radius,), density, pos=(0.0, 0.0, z))


def _capsule(name: str, radius: float, z0: float, z1: float, density: float) -> _Geom:
    return _Geom(name, _CAPSULE, (radius,), density, fromto=(0.0, 0.0, z0, 0.0, 0.0, z1))


# ASE's dimensions, densities (kg/m^3) and joint limits (deg); the left limbs mirror the right ones.
_PELVIS_GEOMS = (_sphere("pelvis", 0.09, 0.07, 2226), _sphere("upper_waist", 0.07, 0.205, 2226))
_CENTRE: tuple[_Body, ...] = (
    _Body(
        "torso",
        "pelvis",
        (0.0, 0.0, 0.236151),
        _xyz("abdomen", (-60, 60), (-60, 90), (-50, 50)),
        (
            _sphere("torso", 0.11, 0.12, 1794),
            _Geom(
                "right_clavicle",
                _CAPSULE,
                (0.045,),
                1100,
                fromto=(-0.0060125, -0.0457775, 0.2287955, -0.016835, -0.128177, 0.2376182),
            ),
            _Geom(
                "left_clavicle",
                _CAPSULE,
                (0.045,),
                1100,
                fromto=(-0.0060125, 0.0457775, 0.2287955, -0.016835, 0.128177, 0.2376182),
            ),
        ),
    ),
    _Body(
        "head",
        "torso",
        (0.0, 0.0, 0.223894),
        _xyz("neck", (-50, 50), (-40, 60), (-45, 45)),
        (_sphere(HEAD_GEOM, 0.095, 0.175, 1081),),
    ),
)
_RIGHT_ARM: tuple[_Body, ...] = (
    _Body(
        "right_upper_arm",
        "torso",
        (-0.02405, -0.18311, 0.2435),
        _xyz("right_shoulder", (-180, 45), (-180, 60), (-90, 90)),
        (_capsule("right_upper_arm", 0.045, -0.05, -0.23, 982),),
    ),
    _Body(
        "right_lower_arm",
        "right_upper_arm",
        (0.0, 0.0, -0.274788),
        (_Joint("right_elbow", 1, (-160, 0)),),
        (_capsule("right_lower_arm", 0.04, -0.0525, -0.1875, 1056),),
    ),
    # The hand's frame sits at the wrist; its sphere is where ASE's hand is (0.259 below the elbow).
    _Body(
        "right_hand",
        "right_lower_arm",
        (0.0, 0.0, -0.21),
        (),
        (_sphere("right_hand", 0.04, _HAND_SPHERE_Z_M, 1865),),
    ),
)
# Playing hand only: flexion toward the palm (+x), ulnar deviation (+y), pronation (+z).
_RIGHT_WRIST: tuple[_Joint, ...] = _xyz("right_wrist", (-70, 80), (-25, 35), (-90, 90))
_RIGHT_LEG: tuple[_Body, ...] = (
    _Body(
        "right_thigh",
        "pelvis",
        (0.0, -0.084887, 0.0),
        _xyz("right_hip", (-60, 15), (-140, 60), (-60, 35)),
        (_capsule("right_thigh", 0.055, -0.06, -0.36, 1269),),
    ),
    _Body(
        "right_shin",
        "right_thigh",
        (0.0, 0.0, -_THIGH_M),
        (_Joint("right_knee", 1, (0, 160)),),
        (_capsule("right_shin", 0.05, -0.045, -0.355, 1014),),
    ),
    _Body(
        "right_foot",
        "right_shin",
        (0.0, 0.0, -_SHIN_M),
        _xyz("right_ankle", (-30, 30), (-55, 55), (-40, 40)),
        (_Geom("right_foot", _BOX, (0.0885, 0.045, 0.0275), 1141, pos=(0.045, 0.0, -0.0225)),),
    ),
)
# Body pairs whose contacts are dropped: the thighs only ever graze each other, and then jitter.
_EXCLUDED_PAIRS: tuple[tuple[str, str], ...] = (("right_thigh", "left_thigh"),)
_SKIN_RGBA = (0.85, 0.65, 0.52, 1.0)


def _mirror_name(name: str) -> str:
    if name.startswith("right_"):
        return "left_" + name.removeprefix("right_")
    if name.startswith("left_"):
        return "right_" + name.removeprefix("left_")
    return name


def _mirror_vec(v: tuple[float, ...]) -> tuple[float, ...]:
    """Reflect one or more concatenated 3-vectors across the sagittal plane (y -> -y)."""
    return tuple(-c if i % 3 == 1 else c for i, c in enumerate(v))


def _mirror_quat(q: tuple[float, ...]) -> tuple[float, ...]:
    """The frame M R M with M = diag(1, -1, 1): the mirror image of a frame, kept right-handed."""
    w, x, y, z = q
    return (w, -x, y, -z)


def _mirror_body(b: _Body) -> _Body:
    joints = tuple(
        _Joint(
            _mirror_name(j.name), j.axis, j.range_deg if j.axis == 1 else (-j.range_deg[1], -j.range_deg[0])
        )
        for j in b.joints
    )
    geoms = tuple(
        replace(
            g,
            name=_mirror_name(g.name),
            pos=_mirror_vec(g.pos),
            fromto=None if g.fromto is None else _mirror_vec(g.fromto),
        )
        for g in b.geoms
    )
    return _Body(_mirror_name(b.name), _mirror_name(b.parent), _mirror_vec(b.pos), joints, geoms)


def _limbs(config: PlayerConfig) -> tuple[_Body, ...]:
    """All bodies but the pelvis in tree (= BODY_NAMES) order; the playing hand carries the wrist."""

    def arm(mirror: bool) -> list[_Body]:
        playing = config.handedness == ("left" if mirror else "right")
        bodies = [
            replace(b, joints=_RIGHT_WRIST) if playing and b.name == "right_hand" else b for b in _RIGHT_ARM
        ]
        return [_mirror_body(b) for b in bodies] if mirror else bodies

    return (*_CENTRE, *arm(False), *arm(True), *_RIGHT_LEG, *map(_mirror_body, _RIGHT_LEG))


def _joints(config: PlayerConfig) -> tuple[_Joint, ...]:
    return tuple(j for b in _limbs(config) for j in b.joints)


def joint_names(config: PlayerConfig) -> tuple[str, ...]:
    """The 31 hinge names (unprefixed) in qpos and actuator order; the wrists follow the playing elbow."""
    return tuple(j.name for j in _joints(config))


def joint_ranges_rad(config: PlayerConfig) -> np.ndarray:
    """(31, 2) joint limits in radians, `joint_names` order; they are also the actuators' ctrl ranges."""
    return np.radians(np.array([j.range_deg for j in _joints(config)], dtype=float))


def joint_gains(config: PlayerConfig) -> tuple[PdGains, ...]:
    """The gains of the 31 hinges in `joint_names` order, scaled to the player's height."""
    return tuple(PD_GAINS[j.group].scaled(config.height_m) for j in _joints(config))


def mirror_action_map(config: PlayerConfig) -> tuple[np.ndarray, np.ndarray]:
    """`(perm, sign)` with `a = sign * a_mirror[perm]`: the mirror-image player's actions become `config`'s.

    For a left-hander `a_mirror` is a right-hander's (of the same height), and vice versa. It maps
    PD targets, joint angles and joint velocities alike: x and z hinges change sign, y hinges keep it.
    """
    other = {name: i for i, name in enumerate(joint_names(config.mirrored()))}
    joints = _joints(config)
    perm = np.array([other[_mirror_name(j.name)] for j in joints], dtype=np.int64)
    sign = np.array([1.0 if j.axis == 1 else -1.0 for j in joints])
    return perm, sign


# The right-hander's ready stance, legs by inverse kinematics: each ankle relative to its hip in the
# heading frame (forward, outward, down; base units), feet flat. Under ASE's gains it is only marginally
# stable (docs/bodies.md): the forward offset puts the centre of mass mid-foot once it sags.
_READY_PELVIS_PITCH_RAD = math.radians(15.0)
_READY_ANKLE_FROM_HIP_M: Mapping[str, tuple[float, float, float]] = MappingProxyType(
    {"right": (0.083, 0.06, 0.79), "left": (0.083, 0.06, 0.79)}
)
# Upper body, degrees; unlisted hinges are 0.
_READY_UPPER_DEG: Mapping[str, float] = MappingProxyType(
    {
        "abdomen_y": 15.0,
        "neck_y": -25.0,
        "right_shoulder_x": -10.0,
        "right_shoulder_z": 30.0,
        "right_elbow": -90.0,
        "right_wrist_y": 20.0,
        "right_wrist_z": -25.0,
        "left_shoulder_x": 15.0,
        "left_shoulder_y": 15.0,
        "left_shoulder_z": -20.0,
        "left_elbow": -90.0,
    }
)


def _rot(axis: int, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def _right_leg_ik(forward: float, outward: float, down: float, pitch: float) -> dict[str, float]:
    """Right hip x/y, knee and ankle angles (rad) that put the ankle at the offset, foot flat and straight."""
    t = _rot(1, pitch).T @ np.array([forward, -outward, -down])  # the offset in the pitched pelvis frame
    dist = float(np.linalg.norm(t))
    knee = math.pi - math.acos((_THIGH_M**2 + _SHIN_M**2 - dist**2) / (2 * _THIGH_M * _SHIN_M))
    hip_x = math.atan2(t[1], -t[2])
    # After hip_x the leg lies in the pelvis' x-z plane, where R_y(b) adds b to the angle atan2(x, z).
    shank_x, shank_z = -_SHIN_M * math.sin(knee), -_THIGH_M - _SHIN_M * math.cos(knee)
    hip_y = math.remainder(math.atan2(t[0], -math.hypot(t[1], t[2])) - math.atan2(shank_x, shank_z), math.tau)
    # The foot's world orientation R_y(pitch) R_x(hip_x) R_y(hip_y + knee) R_ankle must be the identity;
    # R_ankle = R_x(a) R_y(b) R_z(c) has r[0,2] = sin b, r[1,2] = -sin a cos b, r[0,1] = -cos b sin c.
    r = (_rot(1, pitch) @ _rot(0, hip_x) @ _rot(1, hip_y + knee)).T
    return {
        "right_hip_x": hip_x,
        "right_hip_y": hip_y,
        "right_knee": knee,
        "right_ankle_x": math.atan2(-r[1, 2], r[2, 2]),
        "right_ankle_y": math.asin(r[0, 2]),
        "right_ankle_z": math.atan2(-r[0, 1], r[0, 0]),
    }


def ready_root_quat(yaw_rad: float) -> np.ndarray:
    """Pelvis orientation (w, x, y, z) of the ready stance for a player heading `yaw_rad` (0: facing +x)."""
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    cp, sp = math.cos(_READY_PELVIS_PITCH_RAD / 2), math.sin(_READY_PELVIS_PITCH_RAD / 2)
    return np.array([cy * cp, -sy * sp, cy * sp, sy * cp])  # R_z(yaw) R_y(pitch)


def ready_pose(config: PlayerConfig) -> np.ndarray:
    """The 31 hinge angles (rad, `joint_names` order) of the ready stance, pelvis as in `ready_root_quat`."""
    right = PlayerConfig("right", config.height_m)
    angles = {name: math.radians(_READY_UPPER_DEG.get(name, 0.0)) for name in joint_names(right)}
    angles.update(_right_leg_ik(*_READY_ANKLE_FROM_HIP_M["right"], _READY_PELVIS_PITCH_RAD))
    # The left leg is solved as a right leg and mirrored: its x and z hinges change sign.
    left = _right_leg_ik(*_READY_ANKLE_FROM_HIP_M["left"], _READY_PELVIS_PITCH_RAD)
    angles.update({_mirror_name(n): -a if n.endswith(("_x", "_z")) else a for n, a in left.items()})
    pose = np.array([angles[n] for n in joint_names(right)])
    if config.handedness == "right":
        return pose
    perm, sign = mirror_action_map(config)
    return sign * pose[perm]


def _paddle_mount(scale: float, mirror: bool) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Paddle frame pos/quat in the playing hand's frame: handle across the palm, blade past the thumb."""
    # Right hand: fingers along -z, thumb +x, palm normal +y; the forehand face is on the palm side.
    x_axis = np.array([math.sin(GRIP_TILT_RAD), 0.0, -math.cos(GRIP_TILT_RAD)])
    z_axis = np.array([0.0, 1.0, 0.0])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([x_axis, np.cross(z_axis, x_axis), z_axis]).flatten())
    handle_centre = np.array([0.0, _PALM_OFFSET_M, _HAND_SPHERE_Z_M]) * scale
    # paddle.py puts the handle's centre this far from the blade centre, along -x.
    blade_centre = handle_centre + (PADDLE.blade_radius_m + PADDLE.handle_length_m / 2 - 0.005) * x_axis
    pos, q = tuple(blade_centre.tolist()), tuple(quat.tolist())
    return (_mirror_vec(pos), _mirror_quat(q)) if mirror else (pos, q)


def add_humanoid(
    spec: mujoco.MjSpec,
    config: PlayerConfig,
    prefix: str,
    pos: tuple[float, float, float] = (0.0, 0.0, 1.0),
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
    motors: bool = False,
) -> mujoco.MjsBody:
    """Add one player under the world body: 15 bodies, free joint `{prefix}root`, 31 position actuators
    (ASE's gains), or with `motors` torque motors at the same limits (the whole-body controller's).

    `pos`/`quat` place the pelvis (the hip joints' midpoint). The paddle (site `{prefix}paddle`) never
    collides here: the ball lives in a separate world. Returns the pelvis body.
    """
    s = config.scale
    unit = math.degrees(1.0) if spec.compiler.degree else 1.0  # joint ranges follow the spec's angle unit
    pelvis = spec.worldbody.add_body(name=f"{prefix}pelvis", pos=list(pos), quat=list(quat))
    pelvis.add_freejoint(name=f"{prefix}{ROOT_JOINT}")
    bodies = {"pelvis": pelvis}
    placed = [(pelvis, g) for g in _PELVIS_GEOMS]
    for b in _limbs(config):
        body = bodies[b.parent].add_body(name=f"{prefix}{b.name}", pos=[c * s for c in b.pos])
        bodies[b.name] = body
        placed += [(body, g) for g in b.geoms]
        for j in b.joints:
            axis = [0.0, 0.0, 0.0]
            axis[j.axis] = 1.0
            body.add_joint(
                name=f"{prefix}{j.name}",
                type=mujoco.mjtJoint.mjJNT_HINGE,
                axis=axis,
                range=[math.radians(a) * unit for a in j.range_deg],
                limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                armature=PD_GAINS[j.group].scaled(config.height_m).armature_kgm2,
            )
    for body, g in placed:
        where = (
            {"fromto": [c * s for c in g.fromto]} if g.fromto is not None else {"pos": [c * s for c in g.pos]}
        )
        body.add_geom(
            name=f"{prefix}{g.name}",
            type=g.kind,
            size=[c * s for c in g.size] + [0.0] * (3 - len(g.size)),
            density=g.density_kgpm3,
            rgba=list(_SKIN_RGBA),
            **where,
        )
    for j, gains in zip(_joints(config), joint_gains(config), strict=True):
        act = spec.add_actuator(
            name=f"{prefix}{j.name}", target=f"{prefix}{j.name}", trntype=mujoco.mjtTrn.mjTRN_JOINT
        )
        limit = [-gains.force_limit_nm, gains.force_limit_nm]
        if motors:
            act.set_to_motor()
            act.ctrllimited, act.ctrlrange = mujoco.mjtLimited.mjLIMITED_TRUE, limit
        else:
            act.set_to_position(kp=gains.kp_nm_per_rad, kv=gains.kv_nms_per_rad, inheritrange=True)
        act.forcelimited, act.forcerange = mujoco.mjtLimited.mjLIMITED_TRUE, limit
    for a, b in _EXCLUDED_PAIRS:
        spec.add_exclude(bodyname1=f"{prefix}{a}", bodyname2=f"{prefix}{b}")
    mount_pos, mount_quat = _paddle_mount(s, mirror=config.handedness == "left")
    add_paddle(bodies[f"{config.handedness}_hand"], prefix, pos=mount_pos, quat=mount_quat, collide=False)
    return pelvis
