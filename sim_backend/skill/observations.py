"""Observations in each player's heading frame (yaw removed), so one policy serves both sides.

Humanoid body state (96 with ball and target, the paper's s, b and y): root height (1), root
orientation as the first two columns of its heading-frame rotation (6), root linear and angular
velocity (3 + 3), joint angles and velocities (31 + 31), paddle position relative to the root,
its face normal and velocity (3 + 3 + 3). Ball (9, as the paper's b): ball velocity, ball minus
root, ball minus paddle. Target (3, the paper's y): ball minus target.
Floating paddle: paddle position relative to its side's ready point, face normal, velocity (9).
"""

from __future__ import annotations

import numpy as np

from sim_backend.world.ball_world import quat_to_mat
from sim_backend.world.dimensions import BALL, TABLE

HUMANOID_BODY_SIZE = 1 + 6 + 3 + 3 + 31 + 31 + 9
FLOATING_BODY_SIZE = 9
BALL_SIZE = 9
TARGET_SIZE = 3


def heading_rotation(yaw: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations from world into the heading frame (rotate by -yaw about z)."""
    c, s = np.cos(yaw), np.sin(yaw)
    z, o = np.zeros_like(yaw), np.ones_like(yaw)
    return np.stack([np.stack([c, s, z], -1), np.stack([-s, c, z], -1), np.stack([z, z, o], -1)], -2)


def yaw_of(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = np.moveaxis(quat, -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _apply(rot: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("nij,nj->ni", rot, v)


def humanoid_body(
    root_qpos: np.ndarray,
    root_qvel: np.ndarray,
    joint_qpos: np.ndarray,
    joint_qvel: np.ndarray,
    paddle_pos: np.ndarray,
    paddle_quat: np.ndarray,
    paddle_vel: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body part of the observation (n, HUMANOID_BODY_SIZE), plus heading rotations and root positions."""
    root_pos, root_quat = root_qpos[:, 0:3], root_qpos[:, 3:7]
    heading = heading_rotation(yaw_of(root_quat))
    root_rot = np.einsum("nij,njk->nik", heading, quat_to_mat(root_quat))
    ang_world = np.einsum("nij,nj->ni", quat_to_mat(root_quat), root_qvel[:, 3:6])
    normal = quat_to_mat(paddle_quat)[:, :, 2]
    obs = np.concatenate(
        [
            root_pos[:, 2:3],
            root_rot[:, :, 0],
            root_rot[:, :, 1],
            _apply(heading, root_qvel[:, 0:3]),
            _apply(heading, ang_world),
            joint_qpos,
            joint_qvel,
            _apply(heading, paddle_pos - root_pos),
            _apply(heading, normal),
            _apply(heading, paddle_vel),
        ],
        axis=-1,
    )
    return obs, heading, root_pos


def floating_body(
    side: int, paddle_pos: np.ndarray, paddle_quat: np.ndarray, paddle_vel: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Floating paddle part (n, 9), plus heading rotations and the side's ready point (as the 'root')."""
    n = len(paddle_pos)
    heading = heading_rotation(np.full(n, 0.0 if side == 0 else np.pi))
    sign = -1.0 if side == 0 else 1.0
    anchor = np.tile([sign * (TABLE.half_length_m + 0.35), 0.0, TABLE.surface_z_m + 0.22], (n, 1))
    normal = quat_to_mat(paddle_quat)[:, :, 2]
    obs = np.concatenate(
        [_apply(heading, paddle_pos - anchor), _apply(heading, normal), _apply(heading, paddle_vel)], axis=-1
    )
    return obs, heading, anchor


def ball_part(
    heading: np.ndarray, root: np.ndarray, paddle_pos: np.ndarray, ball_pos: np.ndarray, ball_vel: np.ndarray
) -> np.ndarray:
    """(n, 9): ball velocity, ball - root, ball - paddle, in the heading frame."""
    return np.concatenate(
        [_apply(heading, ball_vel), _apply(heading, ball_pos - root), _apply(heading, ball_pos - paddle_pos)],
        axis=-1,
    )


def target_part(heading: np.ndarray, ball_pos: np.ndarray, target_xy: np.ndarray) -> np.ndarray:
    """(n, 3): ball minus the landing target (on the table surface, at ball-centre height)."""
    target = np.concatenate(
        [target_xy, np.full((len(target_xy), 1), TABLE.surface_z_m + BALL.radius_m)], axis=-1
    )
    return _apply(heading, ball_pos - target)


def mirror_state(state: list[np.ndarray], perm: np.ndarray, sign: np.ndarray) -> list[np.ndarray]:
    """Reflect a player's state and reference in the x-z plane; hinges through `a' = sign * a[perm]`."""
    root_q, root_v, hinges, hinge_v, paddle_pos, paddle_quat, paddle_vel, ref_q = (a.copy() for a in state)
    m = np.array([1.0, -1.0, 1.0])
    for q in (root_q, ref_q):
        q[:, 1] *= -1.0
        q[:, 4] *= -1.0  # (w, x, y, z) -> (w, -x, y, -z)
        q[:, 6] *= -1.0
    ref_q[:, 7:] = sign * ref_q[:, 7:][:, perm]
    root_v[:, 0:3] *= m
    root_v[:, 3:6] *= -m  # the local angular velocity is a pseudovector: (-wx, wy, -wz)
    paddle_quat[:, 1] *= -1.0
    paddle_quat[:, 3] *= -1.0
    return [
        root_q,
        root_v,
        sign * hinges[:, perm],
        sign * hinge_v[:, perm],
        paddle_pos * m,
        paddle_quat,
        paddle_vel * m,
        ref_q,
    ]
