"""Export Skill Clip from an action: a rig's pose per frame -> the simulation humanoid's joint angles.

This inverts the bake (bake.bone_channels): a mapped bone's world rotation is G = B B0^T S^T R_rest,
so the body's world rotation is B = G R_rest^T S B0. A body's turn from its parent, L = B_p^T B, is
split into its hinges (R_x(a) R_y(b) R_z(c), or R_y alone for elbows and knees). The root is the
pelvis bone's head. The clip is in player 0's frame (facing +x): motion facing another way is turned
about z by a quarter turn or two. Forward kinematics and writing the clip need MuJoCo and happen in clip_writer.py.
"""

from __future__ import annotations

import bpy
import numpy as np

from . import pose_math, rig


def _unit_rot(m: np.ndarray) -> np.ndarray:
    r = m[..., :3, :3]
    return r / np.linalg.norm(r, axis=-2, keepdims=True)


def sample_pose(
    scene: bpy.types.Scene, arm: bpy.types.Object, bone_map: dict[str, str], frames: np.ndarray
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """World rotations (T, 3, 3) of each mapped bone and the pelvis bone's world head (T, 3) at `frames`."""
    rot = {body: np.empty((len(frames), 3, 3)) for body in bone_map}
    head = np.empty((len(frames), 3))
    bones = {body: arm.pose.bones[bone] for body, bone in bone_map.items()}
    for k, frame in enumerate(frames):
        whole = int(np.floor(frame))
        scene.frame_set(whole, subframe=float(frame - whole))
        world = np.array(arm.matrix_world)
        for body, pb in bones.items():
            rot[body][k] = _unit_rot(world @ np.array(pb.matrix))
        head[k] = (world @ np.append(np.array(bones["pelvis"].head), 1.0))[:3]
    return rot, head


def body_rotations(
    arm: bpy.types.Object, bone_map: dict[str, str], facing: np.ndarray, bone_rot: dict[str, np.ndarray]
) -> dict[str, np.ndarray]:
    """World rotation (T, 3, 3) of every body: mapped ones from their bones, the others their parent's."""
    rot_w = _unit_rot(np.array(arm.matrix_world))
    rest_rot, rest_head = {}, {}
    for body, bone in bone_map.items():
        m = np.array(arm.data.bones[bone].matrix_local)
        rest_rot[body] = _unit_rot(m)
        rest_head[body] = m[:3, 3]
    swings: dict[str, np.ndarray] = {}
    for body in rig.BODY_NAMES:  # as bake.bone_channels, with the zero-pose segments of docs/bodies.md
        child = rig.SEGMENT_CHILD.get(body)
        if body in rig.UPRIGHT or body not in bone_map:
            swings[body] = np.eye(3)
        elif child in bone_map:
            bone_dir = rot_w @ (rest_head[child] - rest_head[body])
            swings[body] = pose_math.swing(facing @ rig.SEGMENT_DIR[body], bone_dir)
        else:
            swings[body] = swings[rig.PARENTS[body]]
    out: dict[str, np.ndarray] = {}
    for body in rig.BODY_NAMES:
        if body in bone_rot:
            out[body] = bone_rot[body] @ (rot_w @ rest_rot[body]).T @ swings[body] @ facing
        else:
            out[body] = out[rig.PARENTS[body]]
    return out


def hinge_angles(local: np.ndarray, axes: str) -> np.ndarray:
    """(T, len(axes)) angles of R_x(a) R_y(b) R_z(c) (axes "xyz") or R_y(b) (axes "y") from (T, 3, 3)."""
    if axes == "y":
        return np.arctan2(local[:, 0, 2], local[:, 0, 0])[:, None]
    a = np.arctan2(-local[:, 1, 2], local[:, 2, 2])
    b = np.arcsin(np.clip(local[:, 0, 2], -1.0, 1.0))
    c = np.arctan2(-local[:, 0, 1], local[:, 0, 0])
    return np.stack([a, b, c], axis=-1)


def qpos_from_pose(body_rot: dict[str, np.ndarray], pelvis_pos: np.ndarray, handedness: str) -> np.ndarray:
    """(T, 38) qpos in player 0's frame: pelvis position, quaternion (w, x, y, z), the 31 hinges.

    The motion is turned about z by the quarter turn nearest to bringing the first frame's pelvis
    heading onto +x (a player at the +x end, or a rig animated facing -y, comes out facing +x).
    """
    forward = body_rot["pelvis"][0][:, 0]
    yaw = np.round(np.arctan2(forward[1], forward[0]) / (np.pi / 2)) * (np.pi / 2)
    c, s = np.cos(-yaw), np.sin(-yaw)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # the rig's forward onto +x
    pelvis = turn @ body_rot["pelvis"]
    columns = [pelvis_pos @ turn.T, pose_math.continuous(pose_math.matrix_to_quat(pelvis))]
    for body, _stem, axes in rig.hinges(handedness):
        local = np.swapaxes(body_rot[rig.PARENTS[body]], -1, -2) @ body_rot[body]
        columns.append(hinge_angles(local, axes))
    return np.concatenate(columns, axis=1)


def rig_facing(arm: bpy.types.Object, builtin: bool, rest_facing: tuple[float, float, float]) -> np.ndarray:
    """The zero-pose body frame B0 of the rig: the built-in rig's pelvis bone rolls its z to forward."""
    if builtin:
        m = np.array(arm.data.bones["pelvis"].matrix_local)
        forward = _unit_rot(np.array(arm.matrix_world)) @ _unit_rot(m)[:, 2]
        return rig.facing_matrix(forward)
    return rig.facing_matrix(np.asarray(rest_facing, dtype=float))
