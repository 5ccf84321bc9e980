"""The mixer's blend (the paper's Eq. 8): joint groups, the sigmoid weights in time around the contact,
and the mixer's context. The controller that applies it is `sim_backend.skill.controller`."""

from __future__ import annotations

import numpy as np

from sim_backend.skill.ball_control import BALL_CONTEXT, ball_context
from sim_backend.skill.bundle import Segment, Spec
from sim_backend.skill.catalog import NUM_SKILLS, SKILLS
from sim_backend.skill.reference import rot_z
from sim_backend.world.humanoid import joint_names

# The mixer (the paper's Eq. 8): PD targets a = phi * a_u + (1 - phi) * a_skill, joint by joint, where a_u
# tracks the universal stroke (the best for the ball of any skill) and a_skill the commanded skill's.
# phi is per joint group and follows a sigmoid in time around the contact, whose level and slope the
# mixer picks per ball (see `blend_weights`).
MIXER_GROUPS = ("legs", "torso", "shoulder", "elbow", "wrist")
MIXER_CONTEXT = Spec(
    (
        *BALL_CONTEXT.segments,
        Segment("universal_skill_one_hot", NUM_SKILLS),
        Segment("universal_contact_from_body", 3),
        Segment("universal_lead_s", 1),
    )
)
MIXER_ACTION = Spec((Segment("blend_level", len(MIXER_GROUPS)), Segment("blend_slope", len(MIXER_GROUPS))))
MIXER_TIME_SCALE_S = 0.3


def mixer_groups(config) -> np.ndarray:
    """(31,) the MIXER_GROUPS index of each hinge: the playing arm's shoulder, elbow and wrist; the
    legs; everything else (abdomen, neck, free arm) is the torso."""

    hand = config.handedness
    out = []
    for n in joint_names(config):
        if n.startswith(f"{hand}_shoulder"):
            out.append(2)
        elif n.startswith(f"{hand}_elbow"):
            out.append(3)
        elif n.startswith(f"{hand}_wrist"):
            out.append(4)
        elif "hip" in n or "knee" in n or "ankle" in n:
            out.append(0)
        else:
            out.append(1)
    return np.array(out)


def blend_weights(action: np.ndarray, t_from_contact_s: float) -> np.ndarray:
    """(5,) phi per joint group at `t_from_contact_s` from the contact (phi = 1: all universal):
    sigmoid(4 level - 2 + 4 slope t / 0.3 s), level and slope the mixer's action clipped to [-1, 1].
    A zero action gives phi = 0.12 throughout: mostly the commanded skill."""
    a = np.clip(np.asarray(action, float), -1.0, 1.0)
    k = len(MIXER_GROUPS)
    return 1.0 / (1.0 + np.exp(-(4.0 * a[:k] - 2.0 + 4.0 * a[k:] * t_from_contact_s / MIXER_TIME_SCALE_S)))


def mixer_context(
    skill_choice, universal_choice, now_s: float, facing_yaw: float, body_xy, target_xy
) -> np.ndarray:
    """(32,) float32: the skill stroke's ball context and what the universal stroke chose instead."""

    rot = rot_z(facing_yaw)
    one_hot = np.zeros(NUM_SKILLS)
    one_hot[SKILLS.index(universal_choice.skill)] = 1.0
    contact = rot_z(universal_choice.yaw) @ universal_choice.stroke.contact_pos + universal_choice.shift
    origin = np.array([body_xy[0], body_xy[1], 0.0])
    extra = np.concatenate(
        [
            one_hot,
            rot.T @ (contact - origin),
            [universal_choice.t_contact_s - now_s - universal_choice.stroke.contact_s],
        ]
    )
    ctx = ball_context(skill_choice, now_s, facing_yaw, body_xy, target_xy)
    return np.concatenate([ctx, extra]).astype(np.float32)
