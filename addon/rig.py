"""Characters: the built-in rig (an armature with a rigidly skinned mesh) and bone maps for user rigs.

The simulation's 15 bodies (docs/bodies.md) map onto bones. The built-in rig is built from the
recording itself: at the zero pose every body frame is parallel to the pelvis, so each bone's rest
head is its parent's plus the child's (constant) offset in the parent's frame, read off frame 0.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import bmesh
import bpy
import numpy as np
from mathutils import Matrix, Vector

from . import pose_math, scene_parts

# The body tree of docs/bodies.md (a contract, in BODY_NAMES order).
PARENTS: dict[str, str | None] = {
    "pelvis": None,
    "torso": "pelvis",
    "head": "torso",
    "right_upper_arm": "torso",
    "right_lower_arm": "right_upper_arm",
    "right_hand": "right_lower_arm",
    "left_upper_arm": "torso",
    "left_lower_arm": "left_upper_arm",
    "left_hand": "left_lower_arm",
    "right_thigh": "pelvis",
    "right_shin": "right_thigh",
    "right_foot": "right_shin",
    "left_thigh": "pelvis",
    "left_shin": "left_thigh",
    "left_foot": "left_shin",
}
BODY_NAMES = tuple(PARENTS)
# The child joint that gives a body's segment its direction (bodies without one are ends).
SEGMENT_CHILD: dict[str, str] = {
    "pelvis": "torso",
    "torso": "head",
    "right_upper_arm": "right_lower_arm",
    "right_lower_arm": "right_hand",
    "left_upper_arm": "left_lower_arm",
    "left_lower_arm": "left_hand",
    "right_thigh": "right_shin",
    "right_shin": "right_foot",
    "left_thigh": "left_shin",
    "left_shin": "left_foot",
}
# Bodies whose rest direction is never corrected toward a user rig's bone (the spine stays upright).
UPRIGHT = ("pelvis", "torso")
# Each segment's direction in its body's frame at the zero pose (docs/bodies.md: the spine's children
# sit straight above, every limb's straight below).
SEGMENT_DIR: dict[str, np.ndarray] = {
    body: np.array([0.0, 0.0, 1.0 if body in UPRIGHT else -1.0]) for body in SEGMENT_CHILD
}
# The humanoid's hinges (docs/bodies.md), in qpos order: (body, joint stem, axes turned about, in order).
# A body with hinges x, y, z turns R_x(a) R_y(b) R_z(c) from its parent; only the playing hand has a wrist.
_HINGES: tuple[tuple[str, str, str], ...] = (
    ("torso", "abdomen", "xyz"),
    ("head", "neck", "xyz"),
    ("right_upper_arm", "right_shoulder", "xyz"),
    ("right_lower_arm", "right_elbow", "y"),
    ("right_hand", "right_wrist", "xyz"),
    ("left_upper_arm", "left_shoulder", "xyz"),
    ("left_lower_arm", "left_elbow", "y"),
    ("left_hand", "left_wrist", "xyz"),
    ("right_thigh", "right_hip", "xyz"),
    ("right_shin", "right_knee", "y"),
    ("right_foot", "right_ankle", "xyz"),
    ("left_thigh", "left_hip", "xyz"),
    ("left_shin", "left_knee", "y"),
    ("left_foot", "left_ankle", "xyz"),
)


def hinges(handedness: str) -> list[tuple[str, str, str]]:
    """The hinges of a `handedness` player: (body, stem, axes), the other hand's wrist left out."""
    other = "left" if handedness == "right" else "right"
    return [h for h in _HINGES if h[0] != f"{other}_hand"]


def joint_names(handedness: str) -> list[str]:
    """The 31 hinge names in qpos order (x, y, z hinges named `<stem>_x` ...; single hinges by their stem)."""
    return [stem if len(axes) == 1 else f"{stem}_{a}" for _, stem, axes in hinges(handedness) for a in axes]


BONE_MAPS: dict[str, dict[str, str]] = {
    "BUILTIN": {name: name for name in BODY_NAMES},
    "MIXAMO": {
        "pelvis": "mixamorig:Hips",
        "torso": "mixamorig:Spine",
        "head": "mixamorig:Neck",
        "right_upper_arm": "mixamorig:RightArm",
        "right_lower_arm": "mixamorig:RightForeArm",
        "right_hand": "mixamorig:RightHand",
        "left_upper_arm": "mixamorig:LeftArm",
        "left_lower_arm": "mixamorig:LeftForeArm",
        "left_hand": "mixamorig:LeftHand",
        "right_thigh": "mixamorig:RightUpLeg",
        "right_shin": "mixamorig:RightLeg",
        "right_foot": "mixamorig:RightFoot",
        "left_thigh": "mixamorig:LeftUpLeg",
        "left_shin": "mixamorig:LeftLeg",
        "left_foot": "mixamorig:LeftFoot",
    },
    # The trunk on Rigify's FK spine (`spine_fk.002`, pivoting at the mid spine as the body's abdomen
    # does), not its `chest` control: `chest` reaches the shoulders through MCH bones that copy half of
    # its turn each, so keyed on it the shoulders ended 1-6 cm (at a hit 17 cm) from where a rigid
    # chain puts them and the arms' fit missed the wrists.
    "RIGIFY": {
        "pelvis": "torso",
        "torso": "spine_fk.002",
        "head": "neck",
        "right_upper_arm": "upper_arm_fk.R",
        "right_lower_arm": "forearm_fk.R",
        "right_hand": "hand_fk.R",
        "left_upper_arm": "upper_arm_fk.L",
        "left_lower_arm": "forearm_fk.L",
        "left_hand": "hand_fk.L",
        "right_thigh": "thigh_fk.R",
        "right_shin": "shin_fk.R",
        "right_foot": "foot_fk.R",
        "left_thigh": "thigh_fk.L",
        "left_shin": "shin_fk.L",
        "left_foot": "foot_fk.L",
    },
    # MPFB's (MakeHuman's) "game_engine" skeleton; its spine_02/03 and clavicles stay at rest.
    "MPFB": {
        "pelvis": "pelvis",
        "torso": "spine_01",
        "head": "neck_01",
        "right_upper_arm": "upperarm_r",
        "right_lower_arm": "lowerarm_r",
        "right_hand": "hand_r",
        "left_upper_arm": "upperarm_l",
        "left_lower_arm": "lowerarm_l",
        "left_hand": "hand_l",
        "right_thigh": "thigh_r",
        "right_shin": "calf_r",
        "right_foot": "foot_r",
        "left_thigh": "thigh_l",
        "left_shin": "calf_l",
        "left_foot": "foot_l",
    },
}
# Controls a map's bones need set to follow the baked FK chain: {map: {pose bone: {property: value}}}.
# Rigify's limbs start in IK (its `IK_FK` slider at 0 on each limb's parent control): with the FK bones
# keyed but the switch left there, the arms and legs stayed stretched toward the IK controls (the rig's
# hand a median 1.0 m from the simulated one). The bake keys these, so the switch holds in the Action.
# Its neck also follows the torso control by half (`neck_follow` 0.5): held at 0, the neck and head ride
# the spine as the body's head rides its torso.
SWITCHES: dict[str, dict[str, dict[str, float]]] = {
    "RIGIFY": {
        **{f"{limb}_parent.{side}": {"IK_FK": 1.0} for limb in ("upper_arm", "thigh") for side in ("L", "R")},
        "torso": {"neck_follow": 0.0, "head_follow": 0.0},
    },
}
# Mixamo exports prefix bones with "mixamorig:" or "mixamorig<N>:"; accept either spelling.
_MIXAMO_PREFIXES = ("mixamorig:", "mixamorig1:", "mixamorig2:", "")

# ASE's body primitives (ASE units, 1.611 m tall), for the built-in mesh: (kind, radius, extra).
_ASE_HEIGHT_M = 1.611
_BALLS = {"pelvis": (0.09, 0.07), "torso": (0.11, 0.12), "head": (0.095, 0.175)}
_HAND = (0.04, -0.048947)
_LIMB_RADII = {"upper_arm": 0.045, "lower_arm": 0.04, "thigh": 0.055, "shin": 0.05}
_FOOT_BOX = ((0.0885, 0.045, 0.0275), (0.045, 0.0, -0.0225))


@dataclass(frozen=True)
class BodyRest:
    """A player's zero pose in world space: each body's frame origin and the facing rotation B0."""

    heads: dict[str, np.ndarray]
    facing: np.ndarray  # 3x3: columns forward, left, up (the body frames at the zero pose)
    scale: float  # player size relative to ASE's 1.611 m body


def body_index(names: list[str]) -> dict[str, int]:
    """Rows of body_pos by contract name (MuJoCo names may carry a player prefix such as `p0_`)."""
    out = {}
    for i, n in enumerate(names):
        body = re.sub(r"^p\d+_", "", n)
        if body in PARENTS:
            out[body] = i
    missing = [b for b in BODY_NAMES if b not in out]
    if missing:
        raise ValueError(f"recording: player bodies lack {', '.join(missing)}")
    return out


def facing_matrix(forward_world: np.ndarray) -> np.ndarray:
    """The zero-pose body frame of a player facing `forward_world` (horizontal): x forward, y left, z up."""
    f = np.array([forward_world[0], forward_world[1], 0.0])
    f /= np.linalg.norm(f)
    up = np.array([0.0, 0.0, 1.0])
    return np.stack([f, np.cross(up, f), up], axis=1)


def zero_pose(rec, player: int) -> BodyRest:
    """World zero pose of `player` built from frame 0: pelvis where it stands, facing the table."""
    idx = body_index(rec.meta["players"][player]["body_names"])
    pos, quat = rec.body_pos[player, 0], rec.body_quat[player, 0]
    rot = pose_math.quat_to_matrix(quat)
    pelvis = pos[idx["pelvis"]]
    facing = facing_matrix(np.array([-np.sign(pelvis[0]) or 1.0, 0.0, 0.0]))
    heads = {"pelvis": pelvis.copy()}
    for body in BODY_NAMES[1:]:
        parent = PARENTS[body]
        offset = rot[idx[parent]].T @ (pos[idx[body]] - pos[idx[parent]])
        heads[body] = heads[parent] + facing @ offset
    height = float(rec.meta["players"][player]["height_m"])
    return BodyRest(heads, facing, height / _ASE_HEIGHT_M)


def _bone_tail(body: str, rest: BodyRest) -> np.ndarray:
    if body in SEGMENT_CHILD:
        return rest.heads[SEGMENT_CHILD[body]]
    f, up = rest.facing[:, 0], rest.facing[:, 2]
    s = rest.scale
    if body == "head":
        return rest.heads[body] + up * 0.27 * s
    if body.endswith("hand"):
        return rest.heads[body] - up * 0.09 * s
    return rest.heads[body] + (f * 0.13 - up * 0.05) * s  # foot: toward the toes


def build_builtin_rig(name: str, rec, player: int, collection: bpy.types.Collection) -> bpy.types.Object:
    """An armature for `player` (a bone per body, named as the body) and its skinned mesh child."""
    rest = zero_pose(rec, player)
    arm_data = bpy.data.armatures.new(name)
    arm = bpy.data.objects.new(name, arm_data)
    collection.objects.link(arm)
    view_layer = bpy.context.view_layer
    previous = view_layer.objects.active
    view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    for body in BODY_NAMES:
        eb = arm_data.edit_bones.new(body)
        eb.head = Vector(rest.heads[body])
        eb.tail = Vector(_bone_tail(body, rest))
        eb.align_roll(Vector(rest.facing[:, 0]))
        if PARENTS[body]:
            eb.parent = arm_data.edit_bones[PARENTS[body]]
            eb.use_connect = False
    bpy.ops.object.mode_set(mode="OBJECT")
    view_layer.objects.active = previous
    for pb in arm.pose.bones:
        pb.rotation_mode = "QUATERNION"
    mesh = _body_mesh(f"{name} Body", rest)
    body_obj = bpy.data.objects.new(f"{name} Body", mesh)
    collection.objects.link(body_obj)
    for body in BODY_NAMES:  # in the order the mesh's deform weights index them
        body_obj.vertex_groups.new(name=body)
    body_obj.parent = arm
    modifier = body_obj.modifiers.new("Armature", "ARMATURE")
    modifier.object = arm
    body_obj.data.materials.append(scene_parts.material("TT Skin", (0.85, 0.65, 0.52, 1.0)))
    return arm


def _body_mesh(name: str, rest: BodyRest) -> bpy.types.Mesh:
    """ASE's spheres, capsules (as ellipsoids) and foot boxes, each vertex weighted 1 to its body's bone."""
    bm = bmesh.new()
    deform = bm.verts.layers.deform.verify()
    s, facing = rest.scale, rest.facing
    up = facing[:, 2]

    def add(verts, group: int) -> None:
        for v in verts:
            v[deform][group] = 1.0

    def frame(origin: np.ndarray, axes: np.ndarray, radii: tuple[float, float, float]) -> Matrix:
        m = np.eye(4)
        m[:3, :3] = axes @ np.diag(radii)
        m[:3, 3] = origin
        return Matrix(m.tolist())

    for group, body in enumerate(BODY_NAMES):
        head = rest.heads[body]
        if body in _BALLS:
            r, z = _BALLS[body]
            m = frame(head + up * z * s, facing, (r * s,) * 3)
            add(
                bmesh.ops.create_uvsphere(bm, u_segments=16, v_segments=10, radius=1.0, matrix=m)["verts"],
                group,
            )
        elif body.endswith("hand"):
            r, z = _HAND
            m = frame(head + up * z * s, facing, (r * s,) * 3)
            add(
                bmesh.ops.create_uvsphere(bm, u_segments=12, v_segments=8, radius=1.0, matrix=m)["verts"],
                group,
            )
        elif body.endswith("foot"):
            (hx, hy, hz), (ox, oy, oz) = _FOOT_BOX
            m = frame(
                head + facing @ np.array([ox, oy, oz]) * s, facing, (2 * hx * s, 2 * hy * s, 2 * hz * s)
            )
            add(bmesh.ops.create_cube(bm, size=1.0, matrix=m)["verts"], group)
        else:
            tail = rest.heads[SEGMENT_CHILD[body]]
            axis = tail - head
            length = float(np.linalg.norm(axis))
            r = _LIMB_RADII[body.split("_", 1)[1]] * s
            z = axis / length
            x = facing[:, 0] - z * np.dot(facing[:, 0], z)
            x /= np.linalg.norm(x)
            axes = np.stack([x, np.cross(z, x), z], axis=1)
            m = frame((head + tail) / 2, axes, (r, r, length / 2 + r * 0.4))
            add(
                bmesh.ops.create_uvsphere(bm, u_segments=12, v_segments=10, radius=1.0, matrix=m)["verts"],
                group,
            )
    mesh = bpy.data.meshes.new(name)
    bm.to_mesh(mesh)
    bm.free()
    for poly in mesh.polygons:
        poly.use_smooth = True
    return mesh


def rig_height(arm: bpy.types.Object) -> float:
    """A character's sole-to-head-top height in its rest pose (world units): the vertical extent of the
    meshes the armature deforms (its children and any mesh with an Armature modifier on it), or without
    any, of its bones (a head bone's tail is the top of the head in Rigify, Mixamo's HeadTop_End ...)."""
    meshes = [
        o for o in bpy.data.objects
        if o.type == "MESH" and (o.parent == arm or any(m.type == "ARMATURE" and m.object == arm for m in o.modifiers))
    ]  # fmt: skip
    if meshes:  # their bounds in the rest pose (a baked pose would crouch or raise an arm)
        pose_position = arm.data.pose_position
        arm.data.pose_position = "REST"
        try:
            bpy.context.view_layer.update()
            zs = [(o.matrix_world @ Vector(c)).z for o in meshes for c in o.bound_box]
        finally:
            arm.data.pose_position = pose_position
            bpy.context.view_layer.update()
    else:
        mw = arm.matrix_world
        zs = [(mw @ p).z for b in arm.data.bones for p in (b.head_local, b.tail_local)]
    return float(max(zs) - min(zs))


def resolve_bone_map(
    arm: bpy.types.Object, preset: str, custom: dict[str, str] | None = None
) -> dict[str, str]:
    """Body name -> bone name on `arm` for a preset (or a custom map); raises ValueError naming what is missing."""
    wanted = dict(custom) if custom else dict(BONE_MAPS[preset])
    bones = arm.data.bones
    out = {}
    for body, bone in wanted.items():
        if body not in PARENTS:
            raise ValueError(f"bone map: unknown body {body!r}; bodies are {', '.join(BODY_NAMES)}")
        candidates = [bone]
        if preset == "MIXAMO" and not custom:
            stem = bone.split(":", 1)[-1]
            candidates = [p + stem for p in _MIXAMO_PREFIXES]
        found = next((c for c in candidates if c in bones), None)
        if found is None:
            raise ValueError(f"bone map: {arm.name!r} has no bone {bone!r} (for body {body!r})")
        out[body] = found
    if "pelvis" not in out:
        raise ValueError("bone map: the pelvis must be mapped (it carries the root motion)")
    return out
