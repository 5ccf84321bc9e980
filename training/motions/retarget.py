"""Retarget a BVH clip onto the simulation humanoid: map bones to bodies, scale, align, then IK on joint positions.

Retargeting by positions works for any rest pose (CMU's arms-down, Mixamo's T-pose): only where each
joint is matters, not how the source skeleton's bone frames are set up.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim_backend.skill.motion_clip import FOOTWORK, LABELS, ROOT_QPOS, MotionClip
from sim_backend.world.humanoid import BODY_NAMES, ready_pose
from training.motions.bvh import BvhClip, BvhError
from training.motions.curves import frame_quat
from training.motions.ik import FrameTarget, solve_clip_ik
from training.motions.kinematics import PlayerModel, forward_kinematics, make_clip, player_model
from training.motions.plan import FPS, posture_cost, ready_frame

# Source axes: (forward, left, up) as signed BVH axes. CMU and Mixamo are Y-up, facing +Z, +X left.
AXES = {"x": 0, "y": 1, "z": 2}
# A planted foot is low and slow.
PLANTED_HEIGHT_M = 0.03
PLANTED_SPEED_MPS = 0.25


@dataclass(frozen=True)
class BoneMap:
    """Which source bone's joint sits at each of our 15 bodies' origins, and the source's axes."""

    bones: dict[str, str]  # our body -> BVH bone
    forward: str = "+z"
    up: str = "+y"

    @classmethod
    def load(cls, path: str | Path) -> BoneMap:
        try:
            raw = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise BvhError(f"{path}: not a readable JSON bone map ({e})") from None
        if not isinstance(raw, dict) or not isinstance(raw.get("bones"), dict):
            raise BvhError(
                f"{path}: a bone map is {{'bones': {{body: bone, ...}}, 'forward': '+z', 'up': '+y'}}"
            )
        return cls(dict(raw["bones"]), raw.get("forward", "+z"), raw.get("up", "+y"))

    def check(self, bvh: BvhClip) -> None:
        """BvhError naming what cannot be mapped: unknown bodies or bones, missing bodies, bad axes."""
        unknown_bodies = sorted(set(self.bones) - set(BODY_NAMES))
        if unknown_bodies:
            raise BvhError(f"bone map names bodies the humanoid does not have: {unknown_bodies}")
        missing = [b for b in BODY_NAMES if b not in self.bones]
        if missing:
            raise BvhError(f"skeleton can't be mapped: no bone given for bodies {missing}")
        unknown = sorted({v for v in self.bones.values()} - set(bvh.names))
        if unknown:
            raise BvhError(f"unknown bones (not in the BVH file): {unknown}")
        for name, axis in (("forward", self.forward), ("up", self.up)):
            if len(axis) != 2 or axis[0] not in "+-" or axis[1] not in AXES:
                raise BvhError(f"bone map {name} axis must be like '+z' or '-x', got {axis!r}")
        if self.forward[1] == self.up[1]:
            raise BvhError("bone map forward and up axes must differ")

    def to_ours(self) -> np.ndarray:
        """3x3 matrix taking source vectors to (forward, left, up)."""
        fwd = np.zeros(3)
        fwd[AXES[self.forward[1]]] = 1.0 if self.forward[0] == "+" else -1.0
        up = np.zeros(3)
        up[AXES[self.up[1]]] = 1.0 if self.up[0] == "+" else -1.0
        return np.stack([fwd, np.cross(up, fwd), up])


def _resample(x: np.ndarray, src_dt: float, fps: float) -> np.ndarray:
    t_src = np.arange(x.shape[0]) * src_dt
    t = np.arange(0.0, t_src[-1] + 1e-9, 1.0 / fps)
    flat = x.reshape(x.shape[0], -1)
    return np.stack([np.interp(t, t_src, flat[:, k]) for k in range(flat.shape[1])], axis=1).reshape(
        len(t), *x.shape[1:]
    )


def mapped_positions(bvh: BvhClip, bone_map: BoneMap, pm: PlayerModel) -> np.ndarray:
    """(T, 15, 3) target positions of our bodies at FPS: source joints in our axes, scaled, aligned to player 0."""
    bone_map.check(bvh)
    idx = [bvh.names.index(bone_map.bones[b]) for b in BODY_NAMES]
    world = bvh.world_positions()[:, idx] @ bone_map.to_ours().T
    # Scale by leg length (hip to ankle through the knee) at the first frame.
    leg = [
        (BODY_NAMES.index(f"{s}_thigh"), BODY_NAMES.index(f"{s}_shin"), BODY_NAMES.index(f"{s}_foot"))
        for s in ("right", "left")
    ]

    def leg_length(p: np.ndarray) -> float:
        return float(np.mean([np.linalg.norm(p[a] - p[b]) + np.linalg.norm(p[b] - p[c]) for a, b, c in leg]))

    ready = ready_frame(pm)
    data_pos = _ready_body_positions(pm)
    src_leg = leg_length(world[0])
    if not src_leg > 1e-6:
        raise BvhError("skeleton can't be mapped: its legs have zero length (hip, knee and ankle coincide)")
    world = world * (leg_length(data_pos) / src_leg)
    # Heading: the first frame's hips span +y (left); the pelvis starts above player 0's stance.
    right, left = world[0, BODY_NAMES.index("right_thigh")], world[0, BODY_NAMES.index("left_thigh")]
    yaw = np.arctan2(left[1] - right[1], left[0] - right[0]) - np.pi / 2
    c, s = np.cos(-yaw), np.sin(-yaw)
    world = world @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
    feet = [BODY_NAMES.index("right_foot"), BODY_NAMES.index("left_foot")]
    shift = np.array(
        [*(ready.pelvis_pos[:2] - world[0, 0, :2]), ready.foot_pos[0, 2] - world[0, feet, 2].min()]
    )
    return _resample(world + shift, bvh.frame_time_s, FPS)


def _ready_body_positions(pm: PlayerModel) -> np.ndarray:
    return forward_kinematics(pm, ready_frame(pm).qpos[None])["body_pos"][0]


def retarget(
    bvh: BvhClip, bone_map: BoneMap, skill: str, contact_frame: int | None = None, source: str = ""
) -> MotionClip:
    """A clip of `skill` from the BVH motion; the contact frame defaults to the paddle's fastest frame."""
    if skill not in LABELS:
        raise BvhError(f"unknown skill {skill!r}; expected one of {LABELS}")
    pm = player_model()
    target = mapped_positions(bvh, bone_map, pm)
    n = target.shape[0]
    if n < 2:
        raise BvhError("the BVH clip has fewer than 2 frames")
    ready = ready_frame(pm)
    body = {name: i for i, name in enumerate(BODY_NAMES)}
    # Pelvis orientation from the hips (y, left) and the lower spine (z, up).
    up = target[:, body["torso"]] - target[:, body["pelvis"]]
    lateral = target[:, body["left_thigh"]] - target[:, body["right_thigh"]]
    pelvis_quat = np.stack([frame_quat(np.cross(lateral[f], up[f]), up[f]) for f in range(n)])
    targets = [FrameTarget(pm.name("pelvis"), "body", target[:, 0], pelvis_quat, 20.0, 5.0)]
    targets += [
        FrameTarget(pm.name(b), "body", target[:, i], None, 10.0) for i, b in enumerate(BODY_NAMES) if i > 0
    ]
    posture = np.repeat(ready.qpos[None], n, axis=0)
    posture[:, ROOT_QPOS:] = ready_pose(pm.config)
    q_init = ready.qpos.copy()
    q_init[:3] = target[0, 0]
    qpos = solve_clip_ik(pm, targets, posture, posture_cost(pm) * 0.05, q_init, FPS)
    feet = [body["right_foot"], body["left_foot"]]
    foot = target[:, feet]
    speed = np.linalg.norm(np.gradient(foot[..., :2], 1.0 / FPS, axis=0), axis=2)
    planted = (foot[..., 2] < ready.foot_pos[0, 2] + PLANTED_HEIGHT_M) & (speed < PLANTED_SPEED_MPS)
    if skill in FOOTWORK:
        cf = -1
    elif contact_frame is None:
        hand = target[:, body[f"{pm.config.handedness}_hand"]]
        cf = int(np.argmax(np.linalg.norm(np.gradient(hand, 1.0 / FPS, axis=0), axis=1)))
    else:
        cf = round(contact_frame * FPS * bvh.frame_time_s)
        if not 0 <= cf < n:
            raise BvhError(f"contact frame {contact_frame} is outside the clip")
    generator = {
        "name": "training.motions.retarget",
        "params": {"source": source, "bones": bone_map.bones, "forward": bone_map.forward, "up": bone_map.up},
    }
    return make_clip(pm, qpos, FPS, skill, cf, planted, generator, Path(source).stem)
