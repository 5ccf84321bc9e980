"""A clip as the whole-body controller follows it: per frame the pose, velocity and acceleration, the
centre of mass, the paddle's pose and motion and the feet's, placed on the floor by a yaw and a shift."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from sim_backend.skill.motion_clip import MotionClip
from sim_backend.skill.reference import ReferenceKinematics, rot_z
from sim_backend.world.humanoid import PlayerConfig


@dataclass
class TrackSample:
    """What the controller tracks at one instant (world frame)."""

    qpos: np.ndarray  # (38,)
    qvel: np.ndarray  # (37,)
    qacc: np.ndarray  # (37,)
    com: np.ndarray
    com_vel: np.ndarray
    com_acc: np.ndarray
    paddle_pos: np.ndarray
    paddle_rot: np.ndarray  # (3, 3)
    paddle_vel: np.ndarray
    paddle_acc: np.ndarray
    paddle_angvel: np.ndarray
    paddle_angacc: np.ndarray
    feet_pos: np.ndarray  # (2, 3) right, left foot geom centres
    feet_rot: np.ndarray  # (2, 3, 3)


class ClipTrack:
    """Forward kinematics of every frame of a clip, in the clip's frame (player 0's stance), once."""

    def __init__(self, clip: MotionClip, config: PlayerConfig, kin: ClipKinematics | None = None,
                 speed: float = 1.0) -> None:  # fmt: skip
        """`speed` < 1 plays the clip slower (every velocity times `speed`, every acceleration times its square)."""
        kin = kin or ClipKinematics(config)
        self.clip = clip
        self.speed = float(speed)
        self.fps = float(clip.fps) * self.speed
        self.n = clip.n_frames
        self.qpos = np.asarray(clip.qpos, float)
        dt = 1.0 / self.fps
        self.qvel = np.zeros((self.n, 37))
        for f in range(self.n):
            a, b = max(f - 1, 0), min(f + 1, self.n - 1)
            if b > a:
                mujoco.mj_differentiatePos(kin.model, self.qvel[f], (b - a) * dt, self.qpos[a], self.qpos[b])
        self.qacc = np.gradient(self.qvel, dt, axis=0)
        com, pad_pos, pad_rot, feet_pos, feet_rot = kin.frames(self.qpos)
        self.com = com
        self.com_vel = np.gradient(com, dt, axis=0)
        self.com_acc = np.gradient(self.com_vel, dt, axis=0)
        self.paddle_pos, self.paddle_rot = pad_pos, pad_rot
        self.paddle_vel = np.gradient(pad_pos, dt, axis=0)
        self.paddle_acc = np.gradient(self.paddle_vel, dt, axis=0)
        # Angular velocity from consecutive rotations: w = log(R_{f+1} R_f^T) / dt (central where possible).
        w = np.zeros((self.n, 3))
        for f in range(self.n):
            a, b = max(f - 1, 0), min(f + 1, self.n - 1)
            if b > a:
                w[f] = rotation_vector(pad_rot[b] @ pad_rot[a].T) / ((b - a) * dt)
        self.paddle_angvel = w
        self.paddle_angacc = np.gradient(w, dt, axis=0)
        self.feet_pos, self.feet_rot = feet_pos, feet_rot
        self.duration_s = (self.n - 1) / self.fps

    def paced(self, speed: float) -> ClipTrack:
        """This track played at `speed` times its pace, without its forward kinematics again: positions
        stay, every rate scales with `speed` and every acceleration with its square (what a track built
        with that speed computes, to round-off)."""
        k = float(speed) / self.speed
        out = copy.copy(self)
        out._packed = None
        out.speed, out.fps, out.duration_s = float(speed), self.fps * k, self.duration_s / k
        for name in ("qvel", "com_vel", "paddle_vel", "paddle_angvel"):
            setattr(out, name, getattr(self, name) * k)
        for name in ("qacc", "com_acc", "paddle_acc", "paddle_angacc"):
            setattr(out, name, getattr(self, name) * (k * k))
        return out

    def sample(self, t_clip_s: float, yaw: float = 0.0, shift=(0.0, 0.0, 0.0)) -> TrackSample:
        """The clip at clip time `t_clip_s` (held before 0 and after its end), turned by `yaw` about the
        world z axis and then shifted by `shift`."""
        u = min(max(float(t_clip_s) * self.fps, 0.0), float(self.n - 1))
        f0 = min(int(u), self.n - 2)
        a = u - f0
        frames = self._frames()
        row = (1 - a) * frames[f0] + a * frames[f0 + 1]  # every per-frame quantity in one interpolation
        if t_clip_s < 0.0 or t_clip_s > self.duration_s:
            row[_RATES] = 0.0  # held: still
        rot = rot_z(yaw)
        shift = np.asarray(shift, float)
        qpos = row[0:38]
        # The root's rotation turned by the yaw about z: (cos(yaw/2), 0, 0, sin(yaw/2)) * q, normalised.
        c, z = math.cos(yaw / 2), math.sin(yaw / 2)
        w, x, y, k = qpos[3:7].tolist()
        q = (c * w - z * k, c * x - z * y, c * y + z * x, c * k + z * w)
        norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        qpos[3:7] = (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)
        # The world's 3-vectors: the root's position, velocity and acceleration (its angular rates stay
        # local), the CoM's, the paddle's and the soles'.
        v = row[_VECTORS].reshape(-1, 3) @ rot.T
        v += _PLACED * shift
        nearest = int(round(u))
        return TrackSample(
            qpos=np.concatenate([v[0], qpos[3:38]]),
            qvel=np.concatenate([v[1], row[41:75]]),
            qacc=np.concatenate([v[2], row[78:112]]),
            com=v[3],
            com_vel=v[4],
            com_acc=v[5],
            paddle_pos=v[6],
            paddle_rot=rot @ self.paddle_rot[nearest],
            paddle_vel=v[7],
            paddle_acc=v[8],
            paddle_angvel=v[9],
            paddle_angacc=v[10],
            feet_pos=v[11:13],
            feet_rot=rot @ self.feet_rot[nearest],  # (3, 3) @ (2, 3, 3): each sole turned
        )

    def _frames(self) -> np.ndarray:
        """(n, 142) the per-frame arrays side by side (`_COLUMNS`), built at the first sample."""
        if getattr(self, "_packed", None) is None:
            self._packed = np.concatenate(
                [getattr(self, name).reshape(self.n, -1) for name, _ in _COLUMNS], axis=1
            )
        return self._packed


# The per-frame arrays in `ClipTrack._frames`' columns, and which of them are rates (zero while held).
_COLUMNS = (("qpos", 38), ("qvel", 37), ("qacc", 37), ("com", 3), ("com_vel", 3), ("com_acc", 3), ("paddle_pos", 3),
            ("paddle_vel", 3), ("paddle_acc", 3), ("paddle_angvel", 3), ("paddle_angacc", 3), ("feet_pos", 6))  # fmt: skip
_START = dict(zip([c for c, _ in _COLUMNS], np.cumsum([0] + [w for _, w in _COLUMNS]).tolist(), strict=False))
_RATES = np.concatenate(
    [np.arange(_START[c], _START[c] + w) for c, w in _COLUMNS if "vel" in c or "acc" in c]
)
# The 3-vectors turned by the yaw, in this order: root position, velocity, acceleration, then com ... feet.
_VECTORS = np.concatenate([np.arange(0, 3), np.arange(38, 41), np.arange(75, 78), np.arange(112, 142)])
_PLACED = np.zeros((13, 1))  # of those, the positions (shifted)
_PLACED[[0, 3, 6, 11, 12]] = 1.0


def rotation_vector(r: np.ndarray) -> np.ndarray:
    """The axis-angle vector of rotation matrix `r` (angle in [0, pi]). Scalar arithmetic: it runs several
    times per body step, where numpy's per-call overhead on 3-vectors dominated."""
    cos = min(1.0, max(-1.0, (float(r[0, 0]) + float(r[1, 1]) + float(r[2, 2]) - 1.0) / 2.0))
    angle = math.acos(cos)
    ax, ay, az = float(r[2, 1] - r[1, 2]), float(r[0, 2] - r[2, 0]), float(r[1, 0] - r[0, 1])
    s = math.sqrt(ax * ax + ay * ay + az * az)
    if s < 1e-9:
        if angle < 1e-6:
            return np.zeros(3)
        # Near pi: the axis from the symmetric part.
        w, v = np.linalg.eigh((r + r.T) / 2.0)
        return v[:, np.argmax(w)] * angle
    k = angle / s
    return np.array([ax * k, ay * k, az * k])


class ClipKinematics(ReferenceKinematics):
    """The reference's scratch body world, reading also the CoM, the paddle's frame and the feet."""

    def __init__(self, config: PlayerConfig) -> None:
        super().__init__(config)
        self.pelvis = int(self.p.body_ids[0])
        self.foot_geoms = self.p.foot_geom_ids

    def frames(self, qpos: np.ndarray):
        n = len(qpos)
        com, pad_pos = np.zeros((n, 3)), np.zeros((n, 3))
        pad_rot = np.zeros((n, 3, 3))
        feet_pos, feet_rot = np.zeros((n, 2, 3)), np.zeros((n, 2, 3, 3))
        m, d = self.model, self.data
        for f in range(n):
            d.qpos[self.adr] = qpos[f]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            com[f] = d.subtree_com[self.pelvis]
            pad_pos[f] = d.site_xpos[self.p.paddle_site_id]
            pad_rot[f] = d.site_xmat[self.p.paddle_site_id].reshape(3, 3)
            feet_pos[f] = d.geom_xpos[self.foot_geoms]
            feet_rot[f] = d.geom_xmat[self.foot_geoms].reshape(2, 3, 3)
        return com, pad_pos, pad_rot, feet_pos, feet_rot


def blend_sample(a: TrackSample, b: TrackSample, w: float, moving: bool = False) -> TrackSample:
    """Posture, pelvis and CoM from `a` toward `b` by the smooth weight of `w` in [0, 1]. `a` is held still
    (its rates count as zero), or with `moving` it is moving: rates and accelerations blended too."""
    w = w * w * (3.0 - 2.0 * w)
    qa = a.qpos.copy()
    if float(qa[3:7] @ b.qpos[3:7]) < 0.0:  # the same root rotation, the nearer sign
        qa[3:7] = -qa[3:7]
    q = (1 - w) * qa + w * b.qpos
    q[3:7] /= np.linalg.norm(q[3:7])
    b.qpos = q
    b.com = (1 - w) * a.com + w * b.com
    if moving:
        b.qvel = (1 - w) * a.qvel + w * b.qvel
        b.qacc = (1 - w) * a.qacc + w * b.qacc
        b.com_vel = (1 - w) * a.com_vel + w * b.com_vel
        b.com_acc = (1 - w) * a.com_acc + w * b.com_acc
    else:
        b.qvel = w * b.qvel
        b.qacc = w * b.qacc
    return b
