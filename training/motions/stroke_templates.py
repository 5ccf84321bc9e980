"""The five strokes of a right-hander as data: where the paddle meets the ball, how fast, and how the body turns.

Positions are in the stance frame: metres from the ready pelvis (x toward the table, y to the player's
left), z above the floor. Angles are radians; a positive yaw turns the player to the left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

Vec3 = tuple[float, float, float]
# Free-arm offsets from the ready pose: shoulder x, y, z and elbow (rad).
Arm4 = tuple[float, float, float, float]


def _deg(*a: float) -> tuple[float, ...]:
    return tuple(math.radians(x) for x in a)


@dataclass(frozen=True)
class StrokeTemplate:
    """One skill's nominal stroke; variations move the contact point and the tempo around it."""

    skill: str
    contact_m: Vec3
    speed_mps: float  # paddle speed at contact
    swing_dir: Vec3  # paddle velocity direction at contact
    face_normal: Vec3  # forehand-face normal at contact
    blade_tip: Vec3  # blade axis (handle to tip) at contact
    backswing_m: Vec3  # end of the backswing, relative to the contact point
    backswing_normal: Vec3
    backswing_tip: Vec3
    follow_m: Vec3  # end of the follow-through, relative to the contact point
    follow_normal: Vec3
    follow_tip: Vec3
    pelvis_yaw_rad: tuple[float, float]  # at the end of the backswing, just after contact
    trunk_twist_rad: tuple[float, float]  # abdomen_z, same two moments
    trunk_lean_rad: tuple[float, float]  # abdomen_y added to the ready lean
    trunk_bend_rad: tuple[float, float]  # abdomen_x (side bend, + toward the left)
    weight_back_m: Vec3  # pelvis shift at the end of the backswing (loading)
    weight_forward_m: Vec3  # pelvis shift just after contact (transfer)
    free_arm_back: Arm4
    free_arm_forward: Arm4
    # Stance: where the feet stand, relative to their ready places (dx, dy), and each foot's yaw.
    stance_forward_m: float
    right_foot_m: tuple[float, float]
    left_foot_m: tuple[float, float]
    foot_yaw_rad: tuple[float, float]
    backswing_s: float  # from ready to the end of the backswing
    recovery_s: float  # from the end of the follow-through back to ready
    # Variation grid: contact offsets (m) and how the body answers them.
    height_offsets_m: tuple[float, ...]
    lateral_offsets_m: tuple[float, ...]
    depth_offsets_m: tuple[float, ...]
    yaw_per_lateral_rad_per_m: float


TEMPLATES: dict[str, StrokeTemplate] = {
    # A topspin drive: paddle from behind the right hip, up and across to the left of the forehead.
    "forehand_drive": StrokeTemplate(
        skill="forehand_drive",
        contact_m=(0.40, -0.50, 1.02),
        speed_mps=9.6,
        swing_dir=(0.70, 0.32, 0.62),
        face_normal=(0.92, 0.12, -0.36),
        blade_tip=(0.05, -1.0, -0.35),
        backswing_m=(-0.36, -0.04, -0.15),
        backswing_normal=(0.55, 0.15, -0.8),
        backswing_tip=(-0.3, -0.9, -0.35),
        follow_m=(0.12, 0.50, 0.42),
        follow_normal=(0.2, 0.85, -0.45),
        follow_tip=(0.6, -0.3, 0.7),
        pelvis_yaw_rad=_deg(-32, 18),
        trunk_twist_rad=_deg(-24, 18),
        trunk_lean_rad=_deg(8, 2),
        trunk_bend_rad=_deg(-8, 4),
        weight_back_m=(-0.03, -0.05, -0.045),
        weight_forward_m=(0.04, 0.05, -0.01),
        free_arm_back=_deg(10, -35, 10, 25),
        free_arm_forward=_deg(5, 20, 0, -25),
        stance_forward_m=0.0,
        right_foot_m=(-0.12, -0.04),
        left_foot_m=(0.04, 0.02),
        foot_yaw_rad=_deg(-15, 5),
        backswing_s=0.42,
        recovery_s=0.45,
        height_offsets_m=(-0.08, 0.0, 0.08),
        lateral_offsets_m=(-0.08, 0.08),
        depth_offsets_m=(-0.07, 0.07),
        yaw_per_lateral_rad_per_m=1.2,
    ),
    # A short push under a short ball: stepped in, low, open face, small and slow.
    "forehand_push": StrokeTemplate(
        skill="forehand_push",
        contact_m=(0.58, -0.30, 0.90),
        speed_mps=3.3,
        swing_dir=(0.92, 0.12, -0.28),
        face_normal=(0.5, 0.05, 0.86),
        blade_tip=(0.55, -0.85, 0.0),
        backswing_m=(-0.17, -0.03, 0.06),
        backswing_normal=(0.45, 0.05, 0.9),
        backswing_tip=(0.5, -0.85, 0.05),
        follow_m=(0.17, 0.04, -0.03),
        follow_normal=(0.5, 0.05, 0.86),
        follow_tip=(0.6, -0.8, 0.0),
        pelvis_yaw_rad=_deg(-10, 4),
        trunk_twist_rad=_deg(-8, 4),
        trunk_lean_rad=_deg(16, 20),
        trunk_bend_rad=_deg(-4, -2),
        weight_back_m=(0.0, -0.02, -0.06),
        weight_forward_m=(0.06, -0.01, -0.08),
        free_arm_back=_deg(15, -10, 0, 15),
        free_arm_forward=_deg(20, -15, 0, 15),
        stance_forward_m=0.25,
        right_foot_m=(0.16, -0.03),
        left_foot_m=(0.0, 0.02),
        foot_yaw_rad=_deg(-10, 5),
        backswing_s=0.40,
        recovery_s=0.40,
        height_offsets_m=(-0.05, 0.0, 0.05),
        lateral_offsets_m=(-0.07, 0.07),
        depth_offsets_m=(-0.06, 0.06),
        yaw_per_lateral_rad_per_m=0.6,
    ),
    # The smash: a high ball hit hard and down, with the whole body turning from far back.
    "forehand_smash": StrokeTemplate(
        skill="forehand_smash",
        contact_m=(0.36, -0.40, 1.46),
        speed_mps=16.0,
        swing_dir=(0.86, 0.32, -0.38),
        face_normal=(0.9, 0.15, -0.4),
        blade_tip=(0.05, -0.55, 0.85),
        backswing_m=(-0.62, -0.25, 0.02),
        backswing_normal=(0.3, -0.3, -0.2),
        backswing_tip=(-0.2, -0.5, 0.85),
        follow_m=(0.30, 0.62, -0.58),
        follow_normal=(0.2, 0.7, -0.7),
        follow_tip=(0.5, 0.2, -0.8),
        pelvis_yaw_rad=_deg(-45, 22),
        trunk_twist_rad=_deg(-32, 26),
        trunk_lean_rad=_deg(-6, 18),
        trunk_bend_rad=_deg(-10, 10),
        weight_back_m=(-0.06, -0.06, -0.04),
        weight_forward_m=(0.07, 0.06, -0.05),
        free_arm_back=_deg(25, -70, 10, 40),
        free_arm_forward=_deg(10, 25, 0, -30),
        stance_forward_m=-0.05,
        right_foot_m=(-0.15, -0.05),
        left_foot_m=(0.05, 0.03),
        foot_yaw_rad=_deg(-20, 5),
        backswing_s=0.48,
        recovery_s=0.50,
        height_offsets_m=(-0.08, 0.0, 0.10),
        lateral_offsets_m=(-0.08, 0.08),
        depth_offsets_m=(-0.06, 0.06),
        yaw_per_lateral_rad_per_m=1.0,
    ),
    # The backhand drive: in front of the body, elbow forward, forearm and wrist flick up and to the right.
    "backhand_drive": StrokeTemplate(
        skill="backhand_drive",
        contact_m=(0.44, 0.00, 1.00),
        speed_mps=8.6,
        swing_dir=(0.72, -0.35, 0.58),
        face_normal=(-0.9, 0.1, 0.35),
        blade_tip=(0.1, 1.0, -0.15),
        backswing_m=(-0.17, 0.08, -0.11),
        backswing_normal=(-0.6, 0.2, 0.75),
        backswing_tip=(0.0, 1.0, -0.3),
        follow_m=(0.16, -0.34, 0.30),
        follow_normal=(-0.5, -0.3, 0.8),
        follow_tip=(0.5, 0.6, 0.5),
        pelvis_yaw_rad=_deg(10, -6),
        trunk_twist_rad=_deg(14, -10),
        trunk_lean_rad=_deg(6, 0),
        trunk_bend_rad=_deg(0, 0),
        weight_back_m=(-0.01, 0.0, -0.04),
        weight_forward_m=(0.03, 0.0, -0.01),
        free_arm_back=_deg(10, 0, 0, 0),
        free_arm_forward=_deg(25, -10, 0, 10),
        stance_forward_m=0.0,
        right_foot_m=(0.02, -0.03),
        left_foot_m=(0.0, 0.03),
        foot_yaw_rad=_deg(-5, 5),
        backswing_s=0.38,
        recovery_s=0.40,
        height_offsets_m=(-0.08, 0.0, 0.08),
        lateral_offsets_m=(-0.07, 0.07),
        depth_offsets_m=(-0.06, 0.06),
        yaw_per_lateral_rad_per_m=0.8,
    ),
    # The backhand push: stepped in, backhand face open under the ball, a short forward press.
    "backhand_push": StrokeTemplate(
        skill="backhand_push",
        contact_m=(0.56, 0.02, 0.90),
        speed_mps=3.0,
        swing_dir=(0.92, -0.12, -0.28),
        face_normal=(-0.5, -0.05, -0.86),
        blade_tip=(0.55, 0.85, 0.0),
        backswing_m=(-0.16, 0.04, 0.06),
        backswing_normal=(-0.45, -0.05, -0.9),
        backswing_tip=(0.5, 0.85, 0.05),
        follow_m=(0.16, -0.04, -0.03),
        follow_normal=(-0.5, -0.05, -0.86),
        follow_tip=(0.6, 0.8, 0.0),
        pelvis_yaw_rad=_deg(5, -2),
        trunk_twist_rad=_deg(6, -3),
        trunk_lean_rad=_deg(16, 20),
        trunk_bend_rad=_deg(0, 0),
        weight_back_m=(0.0, 0.0, -0.06),
        weight_forward_m=(0.05, 0.0, -0.08),
        free_arm_back=_deg(15, -10, 0, 15),
        free_arm_forward=_deg(20, -15, 0, 15),
        stance_forward_m=0.25,
        right_foot_m=(0.10, -0.03),
        left_foot_m=(0.0, 0.03),
        foot_yaw_rad=_deg(-5, 5),
        backswing_s=0.36,
        recovery_s=0.40,
        height_offsets_m=(-0.05, 0.0, 0.05),
        lateral_offsets_m=(-0.07, 0.07),
        depth_offsets_m=(-0.06, 0.06),
        yaw_per_lateral_rad_per_m=0.4,
    ),
}


# The smash as the whole-body controller performs it (the feasible library's source for the smash; the
# authored one above stays the learned stack's reference): no authored smash stood in place at any pace
# from 1.0 to 0.5 (17 of 24 fell even at 0.5, 8 m/s). Per frame, its motion needed up to 0.3-0.44 m g of
# root force the feet could not supply while the pelvis carried the weight 0.12 m sideways over the
# right foot (inverse dynamics of forehand_smash_04 at half pace). This one keeps the weight between the
# feet (no sideways transfer), stands wider and more staggered (right foot 0.25 m back and 0.12 m out, left
# 0.10 m forward and out), turns the pelvis 30 degrees instead of 45, swings the free arm less, and has a
# shorter backswing and follow-through at 12 m/s: all 24 variations stand under the filter, 14 pass the
# inverse-dynamics gate (6.2-10.8 m/s at contact, median 9.0; the feasible forehand drives 5.0-8.8).
WHOLE_BODY_SMASH = replace(
    TEMPLATES["forehand_smash"],
    speed_mps=12.0,
    backswing_m=(-0.50, -0.20, 0.0),
    follow_m=(0.25, 0.45, -0.40),
    pelvis_yaw_rad=_deg(-30, 12),
    trunk_twist_rad=_deg(-22, 16),
    trunk_lean_rad=_deg(-2, 10),
    weight_back_m=(-0.04, 0.0, -0.04),
    weight_forward_m=(0.05, 0.0, -0.05),
    free_arm_back=_deg(20, -40, 10, 30),
    right_foot_m=(-0.25, -0.12),
    left_foot_m=(0.10, 0.10),
)


# Reaching variations, for the feasible library only (the authored library stays the learned stack's): each
# skill's template with the contact further out to either side of where its stance puts it, the feet where
# they are. The authored variations (+-0.07-0.08 m) leave 0.3-0.45 m between the forehand's and the
# backhand's contact points, which the feet had to cover whenever a ball on one side was commanded the
# other skill (docs/wbc.md, "Skill accuracy"); a human plays a backhand in front of the right hip or a
# cramped forehand instead. Measured on the filter (session 22, nominal height, slow tempo): every one of
# these stands except the wide forehand drive, contact 0.20-0.24 m beside the authored one.
REACH_LATERAL_M = 0.22


def reach_template(skill: str) -> StrokeTemplate:
    """`skill`'s template for its reaching variations: the contact `REACH_LATERAL_M` to either side, at
    the template's depth (each height and tempo)."""
    return replace(
        TEMPLATES[skill], lateral_offsets_m=(-REACH_LATERAL_M, REACH_LATERAL_M), depth_offsets_m=(0.0,)
    )
