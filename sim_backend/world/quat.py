"""Small pure-Python quaternion helpers, (w, x, y, z), for per-frame code where numpy's call overhead dominates."""

from __future__ import annotations

import math

Quat = tuple[float, float, float, float]
Vec = tuple[float, float, float]


def mul(a: Quat, b: Quat) -> Quat:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def conj(q: Quat) -> Quat:
    return (q[0], -q[1], -q[2], -q[3])


def rotate(q: Quat, v: Vec) -> Vec:
    """q v q* for a unit quaternion."""
    w, x, y, z = q
    # t = 2 (q_vec x v)
    tx, ty, tz = 2 * (y * v[2] - z * v[1]), 2 * (z * v[0] - x * v[2]), 2 * (x * v[1] - y * v[0])
    return (
        v[0] + w * tx + (y * tz - z * ty),
        v[1] + w * ty + (z * tx - x * tz),
        v[2] + w * tz + (x * ty - y * tx),
    )


def from_axis_angle(axis: Vec, angle: float) -> Quat:
    s = math.sin(0.5 * angle)
    return (math.cos(0.5 * angle), axis[0] * s, axis[1] * s, axis[2] * s)


def relative_axis_angle(q0: Quat, q1: Quat) -> tuple[Vec, float]:
    """World axis and angle (0..pi) of the rotation taking orientation q0 to q1 (q1 = r q0)."""
    r = mul(q1, conj(q0))
    if r[0] < 0:
        r = (-r[0], -r[1], -r[2], -r[3])
    s = math.sqrt(r[1] * r[1] + r[2] * r[2] + r[3] * r[3])
    if s < 1e-12:
        return (1.0, 0.0, 0.0), 0.0
    return (r[1] / s, r[2] / s, r[3] / s), 2.0 * math.atan2(s, r[0])


def from_matrix_columns(x: Vec, y: Vec, z: Vec) -> Quat:
    """Quaternion (w >= 0) of the rotation whose columns are the orthonormal axes x, y, z."""
    m00, m10, m20 = x
    m01, m11, m21 = y
    m02, m12, m22 = z
    t = m00 + m11 + m22
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 > m11 and m00 > m22:
        s = math.sqrt(1.0 + m00 - m11 - m22) * 2
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 > m22:
        s = math.sqrt(1.0 + m11 - m00 - m22) * 2
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = math.sqrt(1.0 + m22 - m00 - m11) * 2
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    n = math.sqrt(sum(c * c for c in q))
    q = tuple(c / n for c in q)
    return q if q[0] >= 0 else tuple(-c for c in q)
