"""Vectorised rotation maths for baking (numpy only): quaternions (w, x, y, z) and 3x3 matrices."""

from __future__ import annotations

import numpy as np


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions -> (..., 3, 3) rotation matrices."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions with w >= 0 (Shepperd's method)."""
    m = np.asarray(m, dtype=float)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    q = np.empty((m.shape[0], 4))
    tr = np.trace(m, axis1=1, axis2=2)
    diag = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], -1)
    case = np.where(tr > diag.max(-1), 3, diag.argmax(-1))
    for c in range(4):
        s = case == c
        if not s.any():
            continue
        a = m[s]
        if c == 3:
            r = np.sqrt(1 + a[:, 0, 0] + a[:, 1, 1] + a[:, 2, 2]) * 2
            q[s] = np.stack(
                [
                    r / 4,
                    (a[:, 2, 1] - a[:, 1, 2]) / r,
                    (a[:, 0, 2] - a[:, 2, 0]) / r,
                    (a[:, 1, 0] - a[:, 0, 1]) / r,
                ],
                -1,
            )
        else:
            i, j, k = c, (c + 1) % 3, (c + 2) % 3
            r = np.sqrt(1 + a[:, i, i] - a[:, j, j] - a[:, k, k]) * 2
            out = np.empty((a.shape[0], 4))
            out[:, 0] = (a[:, k, j] - a[:, j, k]) / r
            out[:, 1 + i] = r / 4
            out[:, 1 + j] = (a[:, j, i] + a[:, i, j]) / r
            out[:, 1 + k] = (a[:, k, i] + a[:, i, k]) / r
            q[s] = out
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return (q / np.linalg.norm(q, axis=-1, keepdims=True)).reshape(*shape, 4)


def continuous(q: np.ndarray) -> np.ndarray:
    """(T, 4) quaternions with signs flipped so consecutive ones lie in the same hemisphere."""
    q = np.array(q, dtype=float)
    if len(q) < 2:
        return q
    flips = np.sum(q[1:] * q[:-1], axis=-1) < 0
    sign = np.concatenate([[1.0], np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)])
    return q * sign[:, None]


def swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3x3) taking direction `a` onto direction `b`."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    v, c = np.cross(a, b), float(np.dot(a, b))
    if c < -1 + 1e-9:
        # Opposite: half a turn about any axis perpendicular to a.
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def swings(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, 3, 3) the smallest rotations taking directions a[t] onto b[t] (T, 3); opposite directions get
    half a turn about an axis square to a."""
    a = np.asarray(a, float) / np.linalg.norm(a, axis=-1, keepdims=True)
    b = np.asarray(b, float) / np.linalg.norm(b, axis=-1, keepdims=True)
    v, c = np.cross(a, b), np.sum(a * b, axis=-1)
    vx = np.zeros(a.shape[:-1] + (3, 3))
    vx[..., 0, 1], vx[..., 0, 2], vx[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    vx[..., 1, 0], vx[..., 2, 0], vx[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    out = np.eye(3) + vx + (vx @ vx) / np.maximum(1 + c, 1e-12)[..., None, None]
    for i in np.flatnonzero(c < -1 + 1e-9):
        out[i] = swing(a[i], b[i])
    return out


def lerp_quat(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    """Normalised linear interpolation from q0 to q1 (taking the short way)."""
    q1 = q1 if np.dot(q0, q1) >= 0 else -q1
    q = (1 - u) * q0 + u * q1
    return q / np.linalg.norm(q)
