"""Smooth time curves for motion planning: minimum-jerk keyframes, Hermite paths, quaternion keyframes."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def minimum_jerk(s: np.ndarray) -> np.ndarray:
    """The minimum-jerk blend 10s^3 - 15s^4 + 6s^5 of s clipped to [0, 1]: zero velocity and acceleration at the ends."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


def _segments(times: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Segment index of each t (held before the first and after the last key) and its phase in [0, 1]."""
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    span = times[k + 1] - times[k]
    return k, np.clip((t - times[k]) / span, 0.0, 1.0)


def _check_times(times: Sequence[float]) -> np.ndarray:
    times = np.asarray(times, dtype=float)
    if len(times) < 2 or np.any(np.diff(times) <= 0):
        raise ValueError(f"key times must be at least two and strictly increasing, got {times.tolist()}")
    return times


def keyframes(times: Sequence[float], values: Sequence, t: np.ndarray) -> np.ndarray:
    """Values (len(t), ...) moving between keys by minimum jerk, at rest at every key (a pose-to-pose channel)."""
    times = _check_times(times)
    values = np.asarray(values, dtype=float)
    k, s = _segments(times, np.asarray(t, dtype=float))
    w = minimum_jerk(s).reshape(-1, *([1] * (values.ndim - 1)))
    return values[k] * (1 - w) + values[k + 1] * w


def hermite(times: Sequence[float], points: Sequence, velocities: Sequence, t: np.ndarray) -> np.ndarray:
    """Positions (len(t), 3) of a cubic Hermite path through `points` with `velocities` (m/s) at the keys."""
    times = _check_times(times)
    p, v = np.asarray(points, dtype=float), np.asarray(velocities, dtype=float)
    k, s = _segments(times, np.asarray(t, dtype=float))
    h = (times[k + 1] - times[k])[:, None]
    s = s[:, None]
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * p[k] + h10 * h * v[k] + h01 * p[k + 1] + h11 * h * v[k + 1]


def slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Spherical interpolation of (w, x, y, z) quaternions, rowwise, the short way round."""
    q0, q1 = np.atleast_2d(q0), np.atleast_2d(q1)
    dot = np.sum(q0 * q1, axis=1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.clip(np.abs(dot), -1.0, 1.0)
    theta = np.arccos(dot)
    w = np.asarray(w, dtype=float).reshape(-1, 1)
    small = theta < 1e-6
    sin = np.where(small, 1.0, np.sin(theta))
    a = np.where(small, 1 - w, np.sin((1 - w) * theta) / sin)
    b = np.where(small, w, np.sin(w * theta) / sin)
    q = a * q0 + b * q1
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def quat_keyframes(times: Sequence[float], quats: Sequence, t: np.ndarray) -> np.ndarray:
    """Orientations (len(t), 4) slerped between key quaternions with minimum-jerk timing."""
    times = _check_times(times)
    quats = np.asarray(quats, dtype=float)
    k, s = _segments(times, np.asarray(t, dtype=float))
    return slerp(quats[k], quats[k + 1], minimum_jerk(s))


def rotation_quat(axis: Sequence[float], angle_rad: float) -> np.ndarray:
    """The (w, x, y, z) quaternion of a rotation by `angle_rad` about `axis`."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    return np.array([np.cos(angle_rad / 2), *(np.sin(angle_rad / 2) * axis)])


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (w, x, y, z) quaternions (broadcasting over leading axes)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def frame_quat(x_axis: Sequence[float], z_axis: Sequence[float]) -> np.ndarray:
    """The (w, x, y, z) orientation whose local z is `z_axis` and local x is `x_axis` made orthogonal to it."""
    z = np.asarray(z_axis, dtype=float)
    z = z / np.linalg.norm(z)
    x = np.asarray(x_axis, dtype=float)
    x = x - (x @ z) * z
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.column_stack([x, y, z])
    # Shepperd's method on the rotation matrix, branch on the largest diagonal term for stability.
    tr = np.trace(m)
    if tr > 0:
        s = 2 * np.sqrt(1 + tr)
        q = [s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2 * np.sqrt(1 + m[i, i] - m[j, j] - m[k, k])
        q = np.empty(4)
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = s / 4
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q) * (1 if q[0] >= 0 else -1)
