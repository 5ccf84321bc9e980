"""Procedural strokes: a skill template and a variation become a motion plan with a kinetic chain.

The paddle accelerates from rest at the end of the backswing to its contact velocity and decelerates
through the follow-through (cubic Hermite segments). The body's channels reach their backswing and
forward extremes earlier the closer they are to the ground: legs (weight transfer) first, then the
pelvis, then the trunk, then the arm, whose motion IK derives from the paddle.
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass

import numpy as np

from sim_backend.world.humanoid import joint_names, ready_pose
from training.motions.curves import (
    frame_quat,
    hermite,
    keyframes,
    minimum_jerk,
    quat_multiply,
    rotation_quat,
    slerp,
)
from training.motions.kinematics import PlayerModel
from training.motions.plan import FPS, MotionPlan, ready_frame
from training.motions.stroke_templates import TEMPLATES, StrokeTemplate

HOLD_S = 0.10
# How much earlier than the paddle each body channel reaches its backswing extreme, and how long after
# contact it reaches its forward extreme: ground up, the kinetic chain.
LEG_TIMING_S = (0.12, 0.00)
PELVIS_TIMING_S = (0.08, 0.03)
TRUNK_TIMING_S = (0.04, 0.07)
# A curved swing is longer than its chord; durations from chord / speed are stretched by this.
PATH_CURVE_FACTOR = 1.08
# Lower contacts are reached by bending the knees: this much pelvis drop per metre of lower contact.
CROUCH_PER_HEIGHT = 0.45
TEMPOS = (0.85, 1.15)
# The face orientation is held tightly around contact, loosely elsewhere, so the arm can take the
# natural path between keys: full weight within CONTACT_WINDOW_S of contact, fading to the floor.
CONTACT_WINDOW_S = 0.04
ORIENTATION_FADE_S = 0.12
ORIENTATION_FLOOR = 0.15
# A quicker tempo comes with a slightly faster swing, as when a rally speeds up.
SPEED_SCALE_PER_TEMPO = {0.85: 1.05, 1.15: 0.95}


@dataclass(frozen=True)
class StrokeVariation:
    """One member of a skill's family: contact offsets from the template and a tempo."""

    skill: str
    index: int
    height_offset_m: float
    lateral_offset_m: float
    depth_offset_m: float
    tempo: float  # scales the backswing and recovery durations
    speed_scale: float  # scales the contact speed

    @property
    def name(self) -> str:
        return f"{self.skill}_{self.index:02d}"


def variations(skill: str, template: StrokeTemplate | None = None) -> list[StrokeVariation]:
    """The skill's family: every combination of its contact heights, sides, depths and the two tempos (of
    `template` when given, else the skill's)."""
    t = template or TEMPLATES[skill]
    grid = itertools.product(t.height_offsets_m, t.lateral_offsets_m, t.depth_offsets_m, TEMPOS)
    return [
        StrokeVariation(skill, i, h, y, x, tempo, SPEED_SCALE_PER_TEMPO[tempo])
        for i, (h, y, x, tempo) in enumerate(grid)
    ]


def _yaw_quat(yaw_rad: np.ndarray) -> np.ndarray:
    yaw = np.asarray(yaw_rad, dtype=float)
    return np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=-1)


def _swing_quats(
    times: list[float], quats: list[np.ndarray], profiles: list[str], t: np.ndarray
) -> np.ndarray:
    """Paddle orientation: slerp per segment with the timing of the paddle's own progress along its path."""
    out = np.empty((len(t), 4))
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    for seg in range(len(times) - 1):
        mask = k == seg
        s = np.clip((t[mask] - times[seg]) / (times[seg + 1] - times[seg]), 0, 1)
        # Progress of constant acceleration from rest (s^2) and constant deceleration to rest (2s - s^2).
        w = {"rest": minimum_jerk(s), "accelerate": s**2, "decelerate": 2 * s - s**2}[profiles[seg]]
        out[mask] = slerp(
            np.repeat(quats[seg][None], mask.sum(), 0), np.repeat(quats[seg + 1][None], mask.sum(), 0), w
        )
    return out


def plan_stroke(pm: PlayerModel, v: StrokeVariation, template: StrokeTemplate | None = None) -> MotionPlan:
    """The per-frame targets of one stroke variation (right-handed; the clip frame of kinematics.py), of
    `template` when given (else the skill's)."""
    if pm.config.handedness != "right":
        raise ValueError("strokes are planned for a right-hander; mirror the clip for a left-hander")
    tp: StrokeTemplate = template or TEMPLATES[v.skill]
    ready = ready_frame(pm)
    origin = ready.pelvis_pos * [1, 1, 0] + [tp.stance_forward_m, 0.0, 0.0]
    contact = origin + np.add(tp.contact_m, (v.depth_offset_m, v.lateral_offset_m, v.height_offset_m))
    speed = tp.speed_mps * v.speed_scale
    v_contact = speed * np.asarray(tp.swing_dir) / np.linalg.norm(tp.swing_dir)
    back = contact + np.asarray(tp.backswing_m)
    follow = contact + np.asarray(tp.follow_m)

    # Key times; the contact is moved onto the frame grid so the contact frame is exact.
    t_start = HOLD_S
    t_back = t_start + tp.backswing_s * v.tempo
    t_contact = t_back + 2 * np.linalg.norm(contact - back) / speed * PATH_CURVE_FACTOR
    contact_frame = round(t_contact * FPS)
    shift = contact_frame / FPS - t_contact
    t_start, t_back, t_contact = t_start + shift, t_back + shift, contact_frame / FPS
    t_follow = t_contact + 2 * np.linalg.norm(follow - contact) / speed * PATH_CURVE_FACTOR
    t_recover = t_follow + tp.recovery_s * v.tempo
    n = round((t_recover + HOLD_S) * FPS) + 1
    t = np.arange(n) / FPS
    t_end = (n - 1) / FPS

    # Stance: both feet planted for the whole stroke.
    feet_shift = np.array([[*tp.right_foot_m, 0.0], [*tp.left_foot_m, 0.0]]) + [tp.stance_forward_m, 0, 0]
    foot_pos = np.repeat((ready.foot_pos + feet_shift)[None], n, axis=0)
    foot_quat = np.repeat(_yaw_quat(np.asarray(tp.foot_yaw_rad))[None], n, axis=0)
    stance_pelvis = ready.pelvis_pos + feet_shift.mean(axis=0) * [1, 1, 0]
    stance_yaw = 0.5 * float(np.mean(tp.foot_yaw_rad))

    def chain(timing: tuple[float, float], at_back, at_forward) -> np.ndarray:
        lead, lag = timing
        zero = np.zeros_like(np.asarray(at_back, dtype=float))
        times = [0.0, t_start, t_back - lead, t_contact + lag, t_recover, t_end]
        return keyframes(times, [zero, zero, at_back, at_forward, zero, zero], t)

    crouch = np.array([0.0, 0.0, CROUCH_PER_HEIGHT * v.height_offset_m])
    # A high ball is met rising out of the knees, but the legs load for it all the same.
    weight = chain(
        LEG_TIMING_S, np.add(tp.weight_back_m, np.minimum(crouch, 0.0)), np.add(tp.weight_forward_m, crouch)
    )
    yaw_gain = tp.yaw_per_lateral_rad_per_m * v.lateral_offset_m
    yaw = chain(PELVIS_TIMING_S, tp.pelvis_yaw_rad[0] + yaw_gain, tp.pelvis_yaw_rad[1] + 0.5 * yaw_gain)
    trunk = chain(
        TRUNK_TIMING_S,
        [tp.trunk_bend_rad[0], tp.trunk_lean_rad[0], tp.trunk_twist_rad[0] + 0.5 * yaw_gain],
        [tp.trunk_bend_rad[1], tp.trunk_lean_rad[1], tp.trunk_twist_rad[1]],
    )
    free_arm = chain(TRUNK_TIMING_S, tp.free_arm_back, tp.free_arm_forward)

    pelvis_pos = stance_pelvis + weight
    pelvis_quat = quat_multiply(_yaw_quat(stance_yaw + yaw), ready.pelvis_quat)

    paddle_start = ready.paddle_pos + (stance_pelvis - ready.pelvis_pos)
    times = [0.0, t_start, t_back, t_contact, t_follow, t_recover, t_end]
    zero = np.zeros(3)
    paddle_pos = hermite(
        times,
        [paddle_start, paddle_start, back, contact, follow, paddle_start, paddle_start],
        [zero, zero, zero, v_contact, zero, zero, zero],
        t,
    )
    start_quat = quat_multiply(rotation_quat((0, 0, 1), stance_yaw), ready.paddle_quat)
    paddle_quat = _swing_quats(
        times,
        [
            start_quat,
            start_quat,
            frame_quat(tp.backswing_tip, tp.backswing_normal),
            frame_quat(tp.blade_tip, tp.face_normal),
            frame_quat(tp.follow_tip, tp.follow_normal),
            start_quat,
            start_quat,
        ],
        ["rest", "rest", "accelerate", "decelerate", "rest", "rest"],
        t,
    )

    names = {name: i for i, name in enumerate(joint_names(pm.config))}
    posture = np.repeat(ready_pose(pm.config)[None], n, axis=0)
    for axis, col in enumerate(("abdomen_x", "abdomen_y", "abdomen_z")):
        posture[:, names[col]] += trunk[:, axis]
    # The head keeps facing the ball: the neck undoes most of the pelvis and trunk turn and lean.
    posture[:, names["neck_z"]] -= 0.7 * (yaw + trunk[:, 2])
    posture[:, names["neck_y"]] -= 0.6 * trunk[:, 1]
    posture[:, names["neck_x"]] -= 0.5 * trunk[:, 0]
    for k, col in enumerate(("left_shoulder_x", "left_shoulder_y", "left_shoulder_z", "left_elbow")):
        posture[:, names[col]] += free_arm[:, k]

    near = np.clip((np.abs(t - t_contact) - CONTACT_WINDOW_S) / ORIENTATION_FADE_S, 0.0, 1.0)
    orientation_weight = 1.0 - (1.0 - ORIENTATION_FLOOR) * minimum_jerk(near)

    # The moments a contact sheet shows: ready, backswing, the swing into contact, follow-through, recovery.
    def frame(time_s: float) -> int:
        return min(max(round(time_s * FPS), 0), n - 1)

    phases = {
        "ready": 0,
        "backswing": frame((t_start + t_back) / 2),
        "backswing_end": frame(t_back),
        "forward_swing": frame((t_back + 2 * t_contact) / 3),
        "contact": contact_frame,
        "follow_through": frame((t_contact + t_follow) / 2),
        "follow_through_end": frame(t_follow),
        "recovered": n - 1,
    }
    params = {
        **asdict(v),
        "template": asdict(tp),
        "speed_mps": speed,
        "contact_time_s": t_contact,
        "phases": phases,
    }
    return MotionPlan(
        skill=v.skill,
        pelvis_pos=pelvis_pos,
        pelvis_quat=pelvis_quat,
        foot_pos=foot_pos,
        foot_quat=foot_quat,
        paddle_pos=paddle_pos,
        paddle_quat=paddle_quat,
        posture=posture,
        foot_contact=np.ones((n, 2), dtype=bool),
        contact_frame=contact_frame,
        params=params,
        paddle_orientation_weight=orientation_weight,
    )
