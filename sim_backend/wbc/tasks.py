"""The whole-body controller's tasks as QP costs: each a desired acceleration (feed-forward plus PD on the
error) of the paddle, a swing foot, the centre of mass, the pelvis, the centroidal angular momentum or
the posture, with its weight."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sim_backend.wbc.qp import InverseDynamicsQP, Task
from sim_backend.wbc.track import TrackSample, rotation_vector
from sim_backend.world.dimensions import GRAVITY_MPS2


@dataclass(frozen=True)
class Gains:
    """Stiffness (1/s^2) and damping (1/s) of one task's PD law."""

    kp: float
    kd: float


@dataclass(frozen=True)
class TaskWeights:
    paddle_contact: float = 100.0  # from `contact_before_s` before to `contact_after_s` after a contact
    paddle_free: float = 0.01
    contact_before_s: float = 0.3
    contact_after_s: float = 0.05
    swing_foot: float = 100.0
    com: float = 100.0
    # The CoM's height row at this scale of the others (its weight x scale^2) while the CoM is within
    # `com_band_m` of its plan's height, full again beyond 2 x `com_band_m` (a ramp between): the plan's
    # height is the clip's, which the body's own posture (an arm lower than the clip's) often cannot reach;
    # held at full weight the stance knees locked straight and the QP then raised the arms to lift the CoM.
    # Outside the band the body sank in a push's crouch or rose onto its toes (docs/wbc.md, "The CoM's
    # height").
    com_height_scale: float = 0.03
    com_band_m: float = 0.02
    angular_momentum: float = 2e-4
    pelvis: float = 0.1
    posture: float = 0.1
    paddle_gains: Gains = Gains(900.0, 60.0)
    # The paddle's rotation about its own face normal (the blade turning in its plane, which the ball does not
    # feel) at this scale of its other rows (weight x scale^2). 1: held like the rest.
    paddle_spin: float = 1.0
    foot_gains: Gains = Gains(900.0, 60.0)
    com_gains: Gains = Gains(100.0, 20.0)
    pelvis_gains: Gains = Gains(100.0, 20.0)
    posture_gains: Gains = Gains(100.0, 20.0)
    momentum_damping_per_s: float = 10.0


@dataclass
class PaddleGoal:
    """Where the paddle should be at `t_s`: position, orientation, velocity and angular velocity, with
    accelerations fed forward."""

    pos: np.ndarray
    rot: np.ndarray
    vel: np.ndarray
    angvel: np.ndarray
    acc: np.ndarray
    angacc: np.ndarray


def paddle_goal_of(sample: TrackSample) -> PaddleGoal:
    return PaddleGoal(sample.paddle_pos, sample.paddle_rot, sample.paddle_vel, sample.paddle_angvel,
                      sample.paddle_acc, sample.paddle_angacc)  # fmt: skip


def pose_task(
    qp: InverseDynamicsQP, data: mujoco.MjData, j: np.ndarray, jdq: np.ndarray, have, want, gains: Gains,
    weight: float, name: str,
) -> Task:  # fmt: skip
    """6-D: J qacc + Jdot qd = a_ff + kp e + kd (v* - v), for (pos, rot, vel, angvel, acc, angacc) pairs."""
    pos, rot = have
    g_pos, g_rot, g_vel, g_w, g_acc, g_alpha = want
    v = j @ data.qvel[qp.dofs]
    b = np.empty(6)
    b[0:3] = g_acc + gains.kp * (g_pos - pos) + gains.kd * (g_vel - v[0:3])
    b[3:6] = g_alpha + gains.kp * rotation_vector(g_rot @ rot.T) + gains.kd * (g_w - v[3:6])
    return Task(name, j, b - jdq, weight)


def paddle_task(qp: InverseDynamicsQP, data: mujoco.MjData, goal: PaddleGoal, weight: float,
                gains: Gains, spin_scale: float = 1.0) -> Task:  # fmt: skip
    """The paddle's 6-D task; its angular rows' component along the goal's face normal (the blade's spin in
    its own plane) scaled by `spin_scale`."""
    site = qp.p.paddle_site_id
    j, jdq = qp.jacobians(data, data.site_xpos[site], int(qp.model.site_bodyid[site]), dot=True)
    have = (data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy())
    want = (goal.pos, goal.rot, goal.vel, goal.angvel, goal.acc, goal.angacc)
    task = pose_task(qp, data, j, jdq, have, want, gains, weight, "paddle")
    if spin_scale != 1.0:
        n = goal.rot[:, 2]
        m = np.eye(3) - (1.0 - spin_scale) * np.outer(n, n)
        task.a[3:6] = m @ task.a[3:6]  # (both arrays are this task's own: `jacobians` copies)
        task.b[3:6] = m @ task.b[3:6]
    return task


def foot_task(qp: InverseDynamicsQP, data: mujoco.MjData, foot: int, pos, rot, vel, acc, weight: float,
              gains: Gains) -> Task:  # fmt: skip
    g = qp.foot_geoms[foot]
    j, jdq = qp.jacobians(data, data.geom_xpos[g], int(qp.foot_bodies[foot]), dot=True)
    have = (data.geom_xpos[g].copy(), data.geom_xmat[g].reshape(3, 3).copy())
    want = (pos, rot, vel, np.zeros(3), acc, np.zeros(3))
    return pose_task(qp, data, j, jdq, have, want, gains, weight, f"foot {foot}")


def com_task(qp: InverseDynamicsQP, data: mujoco.MjData, com, com_vel, com_acc, weight: float,
             gains: Gains, height_scale: float = 1.0, band_m: float = 0.02) -> Task:  # fmt: skip
    """Through the contact forces: sum f = m (a* + g), a* = a_ff + kp (c* - c) + kd (v* - v); the height row
    scaled by `height_scale` while the CoM is within `band_m` of `com`'s height, full again at 2 x `band_m`."""
    c, v = qp.com(data)
    a_des = com_acc + gains.kp * (com - c) + gains.kd * (com_vel - v)
    a = qp.force_sum.copy()
    b = qp.mass * (a_des + np.array([0.0, 0.0, GRAVITY_MPS2]))
    if height_scale != 1.0:
        off = abs(float(com[2] - c[2]))
        k = height_scale + (1.0 - height_scale) * float(np.clip(off / band_m - 1.0, 0.0, 1.0))
        a[2] *= k
        b[2] *= k
    return Task("com", a, b, weight, col=qp.nv)


def angular_momentum_task(qp: InverseDynamicsQP, data: mujoco.MjData, weight: float, damping: float) -> Task:
    """Centroidal angular momentum L damped: sum (p_c - com) x f_c = -damping L (corners from `qp.begin`)."""
    c, _ = qp.com(data)
    # Column 4 k + e: the moment (p_k - com) x edge_e of corner k's edge e, i.e. skew(p_k - com) @ edges,
    # linear in the arm: sum_j arm_j (skew(unit_j) @ edges).
    a = ((qp.corner_pos - c) @ qp.edge_moments).reshape(8, 3, 4).transpose(1, 0, 2).reshape(3, 32)
    return Task("angular momentum", a, -damping * qp.angular_momentum(data), weight, col=qp.nv)


def pelvis_task(qp: InverseDynamicsQP, data: mujoco.MjData, want_rot: np.ndarray, want_w: np.ndarray,
                weight: float, gains: Gains) -> Task:  # fmt: skip
    j, jdq = qp.jacobians(data, data.xpos[qp.pelvis], qp.pelvis, dot=True)
    w = j[3:] @ data.qvel[qp.dofs]
    err = rotation_vector(want_rot @ data.xmat[qp.pelvis].reshape(3, 3).T)
    alpha = gains.kp * err + gains.kd * (want_w - w)
    return Task("pelvis", j[3:], alpha - jdq[3:], weight)


def posture_task(qp: InverseDynamicsQP, data: mujoco.MjData, q_ref, qd_ref, qdd_ref, weight: float,
                 gains: Gains) -> Task:  # fmt: skip
    """The 31 hinges toward the reference: qdd* + kp (q* - q) + kd (qd* - qd)."""
    q, qd = data.qpos[qp.p.joint_qpos], data.qvel[qp.p.joint_qvel]
    return Task("posture", _EYE31, qdd_ref + gains.kp * (q_ref - q) + gains.kd * (qd_ref - qd), weight, col=6)


_EYE31 = np.eye(31)
