"""Quality measures of a clip: joint-limit margin, foot sliding, paddle speed, pops, self-penetration."""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass
from functools import cache

import mujoco
import numpy as np

from sim_backend.skill.motion_clip import ROOT_QPOS, MotionClip
from sim_backend.world.humanoid import BODY_NAMES, joint_ranges_rad
from training.motions.kinematics import PlayerModel, player_model

# Paddle speed at contact per skill (m/s), from the issue: pushes short and slow, drives long, the
# smash the largest swing.
CONTACT_SPEED_RANGE_MPS: dict[str, tuple[float, float]] = {
    "forehand_push": (2.0, 5.0),
    "backhand_push": (2.0, 5.0),
    "forehand_drive": (6.0, 12.0),
    "backhand_drive": (6.0, 12.0),
    "forehand_smash": (12.0, 40.0),
}
MAX_FOOT_SLIDE_M = 0.01
# Pops: no hinge faster than a fast human throw (elite shoulder rotation peaks near 50 rad/s) and
# no acceleration a 120 Hz frame can only reach by a jump.
MAX_JOINT_SPEED_RADPS = 50.0
MAX_JOINT_ACCEL_RADPS2 = 3000.0
# Capsule bodies are coarse stand-ins for flesh: contacts shallower than this are grazes.
MAX_PENETRATION_M = 0.01
_FEET = (BODY_NAMES.index("right_foot"), BODY_NAMES.index("left_foot"))


@dataclass(frozen=True)
class ClipQuality:
    """The numbers the library is judged by (worst case over the clip)."""

    joint_limit_margin_rad: float  # smallest distance of any hinge to its limit (negative: outside)
    foot_slide_m: float  # largest horizontal drift of a planted foot within one planted interval
    contact_speed_mps: float  # NaN for footwork
    max_joint_speed_radps: float
    max_joint_accel_radps2: float
    max_penetration_m: float  # deepest overlap between two of the player's own geoms (0: none)

    def as_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}


def joint_limit_margin_rad(clip: MotionClip) -> float:
    """min over frames and hinges of the distance to the nearer limit."""
    lo, hi = joint_ranges_rad(clip.config).T
    q = clip.qpos[:, ROOT_QPOS:]
    return float(np.min(np.minimum(q - lo, hi - q)))


def foot_slide_m(clip: MotionClip) -> float:
    """Worst horizontal drift of a foot (ankle) from where it was planted, over each planted interval."""
    worst = 0.0
    for side, body in enumerate(_FEET):
        planted = clip.foot_contact[:, side]
        xy = clip.body_pos[:, body, :2]
        start = None
        for f in range(clip.n_frames + 1):
            on = f < clip.n_frames and planted[f]
            if on and start is None:
                start = f
            elif not on and start is not None:
                worst = max(worst, float(np.linalg.norm(xy[start:f] - xy[start], axis=1).max()))
                start = None
    return worst


def joint_speed_accel(clip: MotionClip) -> tuple[float, float]:
    """Largest hinge speed (rad/s) and acceleration (rad/s^2) by finite differences."""
    q = clip.qpos[:, ROOT_QPOS:]
    vel = np.diff(q, axis=0) * clip.fps
    acc = np.diff(vel, axis=0) * clip.fps
    return float(np.abs(vel).max()), float(np.abs(acc).max()) if len(acc) else 0.0


@cache
def _collision_model(pm: PlayerModel) -> mujoco.MjModel:
    """The player's model with the paddle's blade made solid, so it too counts as penetrating the body."""
    model = copy.deepcopy(pm.model)
    blade = model.geom(pm.name("blade")).id
    model.geom_contype[blade] = model.geom_conaffinity[blade] = 1
    return model


def max_penetration_m(clip: MotionClip, pm: PlayerModel | None = None) -> float:
    """Deepest contact between two of the player's own geoms over the clip (the world's floor and solid
    table are not the player's)."""
    pm = pm or player_model(clip.config)
    model = _collision_model(pm)
    data = mujoco.MjData(model)
    floor = model.geom("floor").id
    worst = 0.0
    for f in range(clip.n_frames):
        data.qpos[:] = clip.qpos[f]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        for c in data.contact[: data.ncon]:
            own = model.geom_bodyid[c.geom1] and model.geom_bodyid[c.geom2]
            if own and floor not in (c.geom1, c.geom2):
                worst = max(worst, -float(c.dist))
    return worst


def clip_quality(clip: MotionClip) -> ClipQuality:
    """All quality numbers of one clip."""
    speed, accel = joint_speed_accel(clip)
    return ClipQuality(
        joint_limit_margin_rad=joint_limit_margin_rad(clip),
        foot_slide_m=foot_slide_m(clip),
        contact_speed_mps=clip.contact_speed_mps,
        max_joint_speed_radps=speed,
        max_joint_accel_radps2=accel,
        max_penetration_m=max_penetration_m(clip),
    )


def quality_failures(clip: MotionClip, q: ClipQuality) -> list[str]:
    """What is wrong with a clip by the library's standards (empty: nothing)."""
    out = []
    if q.joint_limit_margin_rad < 0:
        out.append(f"a joint is {-q.joint_limit_margin_rad:.4f} rad outside its limit")
    if q.foot_slide_m > MAX_FOOT_SLIDE_M:
        out.append(f"a planted foot slides {q.foot_slide_m * 100:.2f} cm")
    lo, hi = CONTACT_SPEED_RANGE_MPS.get(clip.skill, (-np.inf, np.inf))
    if clip.contact_frame >= 0 and not lo <= q.contact_speed_mps <= hi:
        out.append(f"paddle {q.contact_speed_mps:.2f} m/s at contact, outside {lo}-{hi} m/s")
    if q.max_joint_speed_radps > MAX_JOINT_SPEED_RADPS:
        out.append(f"a joint turns at {q.max_joint_speed_radps:.1f} rad/s")
    if q.max_joint_accel_radps2 > MAX_JOINT_ACCEL_RADPS2:
        out.append(f"a joint accelerates at {q.max_joint_accel_radps2:.0f} rad/s^2")
    if q.max_penetration_m > MAX_PENETRATION_M:
        out.append(f"the body penetrates itself by {q.max_penetration_m * 100:.2f} cm")
    return out
