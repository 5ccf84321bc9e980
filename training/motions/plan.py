"""A motion plan (per-frame targets for pelvis, feet, paddle and posture) and its solution into a clip."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import mujoco
import numpy as np

from sim_backend.skill.motion_clip import ROOT_QPOS, MotionClip
from sim_backend.world.humanoid import joint_names
from training.motions.ik import FrameTarget, solve_clip_ik
from training.motions.kinematics import PlayerModel, make_clip

FPS = 120.0
# Task weights (per metre, per radian). Feet dominate: planted feet must not slide; the pelvis is the
# planned root motion; the paddle is tracked as closely as the arm allows; the posture is a soft prior.
FOOT_COST = (400.0, 100.0)
PELVIS_COST = (40.0, 20.0)
PADDLE_POSITION_COST = 12.0
# In the paddle frame: tilting the face (about x, y) matters far more than spinning the blade about its normal.
PADDLE_ORIENTATION_COST = (3.0, 3.0, 0.6)
# Per-joint-group cost of the posture prior (per radian).
POSTURE_COST = {
    "abdomen": 12.0,
    "neck": 1.0,
    "playing_arm": 0.04,
    "free_arm": 1.5,
    "leg": 0.3,
}


# Standard deviation (frames at FPS) of the temporal filter on the arms.
ARM_SMOOTHING_FRAMES = 1.5


@dataclass(frozen=True)
class ReadyFrame:
    """Poses in the ready stance (world frame) that plans are written relative to."""

    qpos: np.ndarray
    pelvis_pos: np.ndarray
    pelvis_quat: np.ndarray
    foot_pos: np.ndarray  # (2, 3) right, left
    foot_quat: np.ndarray  # (2, 4)
    paddle_pos: np.ndarray
    paddle_quat: np.ndarray


@dataclass(frozen=True)
class MotionPlan:
    """What each frame should look like; IK turns it into joint angles."""

    skill: str
    pelvis_pos: np.ndarray  # (T, 3)
    pelvis_quat: np.ndarray  # (T, 4)
    foot_pos: np.ndarray  # (T, 2, 3)
    foot_quat: np.ndarray  # (T, 2, 4)
    paddle_pos: np.ndarray  # (T, 3)
    paddle_quat: np.ndarray  # (T, 4)
    posture: np.ndarray  # (T, 31) hinge angles the prior pulls toward
    foot_contact: np.ndarray  # (T, 2)
    contact_frame: int
    params: dict
    paddle_orientation_weight: np.ndarray | None = None  # (T,): how much the face orientation matters

    @property
    def n_frames(self) -> int:
        return int(self.pelvis_pos.shape[0])


@cache
def ready_frame(pm: PlayerModel) -> ReadyFrame:
    """Forward kinematics of the ready stance."""
    model, p = pm.model, pm.player
    data = mujoco.MjData(model)
    q = pm.ready_qpos()
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    feet = [
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, pm.name(n)) for n in ("right_foot", "left_foot")
    ]
    paddle_quat = np.empty(4)
    mujoco.mju_mat2Quat(paddle_quat, data.site_xmat[p.paddle_site_id])
    return ReadyFrame(
        qpos=q,
        pelvis_pos=q[0:3].copy(),
        pelvis_quat=q[3:7].copy(),
        foot_pos=data.xpos[feet].copy(),
        foot_quat=data.xquat[feet].copy(),
        paddle_pos=data.site_xpos[p.paddle_site_id].copy(),
        paddle_quat=paddle_quat,
    )


def posture_cost(pm: PlayerModel) -> np.ndarray:
    """Per-DoF (nv,) cost of the posture prior, from POSTURE_COST by joint group."""
    playing = pm.config.handedness
    cost = np.zeros(pm.model.nv)
    for i, name in enumerate(joint_names(pm.config)):
        if name.startswith(("abdomen", "neck")):
            group = name.split("_")[0]
        elif name.startswith(f"{playing}_") and ("shoulder" in name or "elbow" in name or "wrist" in name):
            group = "playing_arm"
        elif "shoulder" in name or "elbow" in name:
            group = "free_arm"
        else:
            group = "leg"
        cost[6 + i] = POSTURE_COST[group]
    return cost


def smooth_arms(pm: PlayerModel, qpos: np.ndarray) -> np.ndarray:
    """Gaussian-filter the arm and neck hinges in time: removes the frame-to-frame chatter IK leaves where
    its targets conflict. The legs are left alone so planted feet stay exactly planted; averages of
    in-limit angles stay in limits."""
    names = joint_names(pm.config)
    cols = [
        ROOT_QPOS + i
        for i, n in enumerate(names)
        if n.startswith(("neck", "right_s", "right_e", "right_w", "left_s", "left_e", "left_w"))
    ]
    radius = int(3 * ARM_SMOOTHING_FRAMES)
    offsets = np.arange(-radius, radius + 1)
    kernel = np.exp(-0.5 * (offsets / ARM_SMOOTHING_FRAMES) ** 2)
    kernel /= kernel.sum()
    padded = np.pad(qpos[:, cols], ((radius, radius), (0, 0)), mode="edge")
    out = qpos.copy()
    out[:, cols] = np.stack(
        [np.convolve(padded[:, c], kernel, mode="valid") for c in range(len(cols))], axis=1
    )
    return out


def solve_plan(pm: PlayerModel, plan: MotionPlan, generator: dict, name: str = "") -> MotionClip:
    """Run whole-body IK over the plan and return the validated clip."""
    ready = ready_frame(pm)
    feet = ("right_foot", "left_foot")
    targets = [
        FrameTarget(pm.name("pelvis"), "body", plan.pelvis_pos, plan.pelvis_quat, *PELVIS_COST),
        *(
            FrameTarget(pm.name(f), "body", plan.foot_pos[:, i], plan.foot_quat[:, i], *FOOT_COST)
            for i, f in enumerate(feet)
        ),
        FrameTarget(
            pm.name("paddle"),
            "site",
            plan.paddle_pos,
            plan.paddle_quat,
            PADDLE_POSITION_COST,
            PADDLE_ORIENTATION_COST,
            plan.paddle_orientation_weight,
        ),
    ]
    posture = np.repeat(ready.qpos[None], plan.n_frames, axis=0)
    posture[:, ROOT_QPOS:] = plan.posture
    q_init = ready.qpos.copy()
    q_init[:3], q_init[3:7] = plan.pelvis_pos[0], plan.pelvis_quat[0]
    qpos = solve_clip_ik(pm, targets, posture, posture_cost(pm), q_init, FPS)
    qpos = smooth_arms(pm, qpos)
    return make_clip(pm, qpos, FPS, plan.skill, plan.contact_frame, plan.foot_contact, generator, name)
