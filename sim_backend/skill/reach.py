"""Reach: a closed-loop correction of the reference's torso and playing arm toward the ball.

The tracker follows its reference, but the body seldom stands where the reference's pelvis is when
the ball arrives (docs/training_runs.md, "Second session", "What limits it, measured"): a clip placed to meet the ball from the
reference's pelvis misses it from the real one. At every control tick before a contact this module
predicts where the paddle will be at the contact if the body goes on following the reference from
where it actually is (the pelvis's present offset from the reference carried to the contact), and
bends the reference's abdomen, shoulder, elbow and wrist joints at the contact (damped least squares
on MuJoCo's site Jacobian, joint limits respected) so that the predicted paddle centre meets the
predicted ball with the reference's face orientation. The correction fades in before the contact and
out after it, so the tracker sees a smooth reference; it changes PD targets only, never forces.

Numpy and MuJoCo only: the runtime (and the Blender add-on) runs it.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sim_backend.world import quat
from sim_backend.world.body_world import build_body_world
from sim_backend.world.humanoid import PlayerConfig, joint_names, joint_ranges_rad


@dataclass(frozen=True)
class ReachConfig:
    damping_m: float = 0.02  # DLS damping (metres of task error)
    orientation_weight_m: float = 0.15  # metres of task per radian of face error
    max_offset_rad: float = 0.9  # per joint
    bias_gain: float = 1.0  # how much of the body's present lag behind its reference to expect at the contact
    iterations: int = 3  # DLS steps per control tick
    fade_in_s: float = 0.45  # the correction grows from zero over this long
    settle_s: float = 0.1  # ... and is whole this long before the contact
    hold_s: float = 0.08  # ... stays whole this long after it
    fade_out_s: float = 0.3  # ... and then fades


def _smooth(a: float) -> float:
    a = min(max(a, 0.0), 1.0)
    return a * a * (3.0 - 2.0 * a)


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector `a` to unit vector `b`."""
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-9:
        return np.eye(3) if c > 0 else -np.eye(3) + 2 * np.outer(_perp(a), _perp(a))
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * kx @ kx


def _perp(a: np.ndarray) -> np.ndarray:
    p = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    return p / np.linalg.norm(p)


class Reach:
    """One player's reach correction (see the module docstring); `offset` is in the 31 hinge order."""

    def __init__(self, config: PlayerConfig, reach: ReachConfig = ReachConfig()) -> None:
        self.config = reach
        world = build_body_world([config])
        self.model, self.data = world.model, mujoco.MjData(world.model)
        self.p = world.players[0]
        names = joint_names(config)
        hand = config.handedness
        chain = [
            i
            for i, n in enumerate(names)
            if n.startswith("abdomen_") or n.startswith(f"{hand}_shoulder") or n.startswith(f"{hand}_elbow")
            or n.startswith(f"{hand}_wrist")
        ]  # fmt: skip
        self.chain = np.array(chain)
        self.dofs = self.p.joint_qvel.start + self.chain
        self.wrist = np.array([i for i, n in enumerate(names) if n.startswith(f"{hand}_wrist")])
        self.ranges = joint_ranges_rad(config)
        self.adr = slice(self.p.root_qpos.start, self.p.joint_qpos.stop)
        self.offset = np.zeros(len(names))
        self._jacp = np.zeros((3, self.model.nv))
        self._jacr = np.zeros((3, self.model.nv))

    def reset(self) -> None:
        self.offset[:] = 0.0

    def weight(self, t_s: float, t_contact_s: float) -> float:
        c = self.config
        if t_s <= t_contact_s + c.hold_s:
            return _smooth(1.0 - (t_contact_s - c.settle_s - t_s) / c.fade_in_s)
        return 1.0 - _smooth((t_s - t_contact_s - c.hold_s) / c.fade_out_s)

    def _paddle(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.data.qpos[self.adr] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        site = self.p.paddle_site_id
        return self.data.site_xpos[site].copy(), self.data.site_xmat[site].reshape(3, 3).copy()

    def _jacobian(self) -> None:
        """The paddle site's position and rotation Jacobians (`_jacp`, `_jacr`) at the pose `_paddle` set."""
        mujoco.mj_comPos(self.model, self.data)  # (the Jacobian needs cdof)
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.p.paddle_site_id)

    def update(
        self,
        actual_root: np.ndarray,
        ref_now: np.ndarray,
        ref_contact: np.ndarray,
        paddle_goal: np.ndarray,
        normal_goal: np.ndarray | None = None,
        bias: np.ndarray | None = None,
    ) -> float:
        """Re-solve the offset for one contact; returns the predicted paddle miss (m) after solving.

        `actual_root`: the pelvis qpos (7) now; `ref_now`, `ref_contact`: reference qpos (38) now and
        at the contact; `paddle_goal`: where the paddle centre should be at the contact;
        `normal_goal`: the forehand-face normal wanted there (None: the reference's face);
        `bias`: the body's hinges now minus the reference it was given for now (31), of which
        `bias_gain` is assumed to persist to the contact.
        """
        c = self.config
        # The face the reference has at the contact (from its own pelvis), turned to `normal_goal`.
        _, want_rot = self._paddle(ref_contact)
        if normal_goal is not None:
            want_rot = _align(want_rot[:, 2], np.asarray(normal_goal, float)) @ want_rot
        # The reference's remaining motion, carried from where the body is.
        q = ref_contact.copy()
        delta = quat.mul(tuple(actual_root[3:7]), quat.conj(tuple(ref_now[3:7])))
        q[0:3] = actual_root[0:3] + (ref_contact[0:3] - ref_now[0:3])
        q[3:7] = quat.mul(delta, tuple(ref_contact[3:7]))
        base = q[7:].copy()
        if bias is not None:
            base[self.chain] += c.bias_gain * np.asarray(bias)[self.chain]
        q_want = np.empty(4)
        mujoco.mju_mat2Quat(q_want, want_rot.ravel())
        err_norm = 0.0
        for i in range(c.iterations + 1):
            q[7:] = np.clip(base + self.offset, self.ranges[:, 0], self.ranges[:, 1])
            pos, rot = self._paddle(q)
            e_pos = np.asarray(paddle_goal, float) - pos
            err_norm = float(np.linalg.norm(e_pos))
            if i == c.iterations:
                break
            # Orientation error: the rotation vector taking the present face to the wanted one.
            q_have, e_rot = np.empty(4), np.zeros(3)
            mujoco.mju_mat2Quat(q_have, rot.ravel())
            mujoco.mju_quat2Vel(e_rot, np.array(quat.mul(tuple(q_want), quat.conj(tuple(q_have)))), 1.0)
            self._jacobian()
            w = c.orientation_weight_m
            jac = np.vstack([self._jacp[:, self.dofs], w * self._jacr[:, self.dofs]])
            err = np.concatenate([e_pos, w * e_rot])
            dq = jac.T @ np.linalg.solve(jac @ jac.T + c.damping_m**2 * np.eye(6), err)
            self.offset[self.chain] = np.clip(
                self.offset[self.chain] + dq, -c.max_offset_rad, c.max_offset_rad
            )
        return err_norm

    def face_turn(self, qpos: np.ndarray, rot_error: np.ndarray, joints: np.ndarray, damping: float = 0.05,
                  hold_weight: float = 1.0) -> np.ndarray:  # fmt: skip
        """The angle changes of `joints` (hinge indices) that turn the paddle, from the body pose `qpos`
        (38), by the world rotation vector `rot_error` while its centre stays put (damped least
        squares; the centre's hold weighted `hold_weight` metres per radian)."""
        self._paddle(qpos)
        self._jacobian()
        cols = self.p.joint_qvel.start + joints
        jac = np.vstack([hold_weight * self._jacp[:, cols], self._jacr[:, cols]])
        err = np.concatenate([np.zeros(3), rot_error])
        return jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(6), err)

    def applied(self, hinges: np.ndarray, weight: float) -> np.ndarray:
        """The reference hinges (31) with `weight` of the offset, inside the joint limits."""
        return np.clip(hinges + weight * self.offset, self.ranges[:, 0], self.ranges[:, 1])
