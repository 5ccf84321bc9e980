"""Whole-body inverse kinematics over a clip with mink: frame targets, a posture prior, hard joint limits."""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import mink
import mujoco
import numpy as np

from training.motions.kinematics import PlayerModel

# Each frame starts from the last frame's solution, so a few Gauss-Newton steps converge.
ITERATIONS_PER_FRAME = 8
FIRST_FRAME_ITERATIONS = 80
# Levenberg-Marquardt damping: keeps steps bounded near singular arm poses.
DAMPING = 1e-3
# Solutions stay this far inside every joint limit, so later resampling cannot cross one.
LIMIT_MARGIN_RAD = 0.01
# A straight elbow or knee is a kinematic singularity where IK flips between branches; solutions keep
# at least this much flexion (the physical limit is 0).
MIN_FLEXION_RAD = math.radians(12.0)
# No hinge moves faster than this between frames: where a target asks for the impossible, IK would
# otherwise jump to another solution branch in one frame (a pop). Fast human throws peak near 40-50 rad/s.
MAX_JOINT_SPEED_RADPS = 40.0


# Geom groups (unprefixed) kept apart by IK: the playing arm and paddle from the trunk and thighs, the
# free arm from the trunk, and the two legs from each other (crossover steps).
_TRUNK = ("torso", "upper_waist", "pelvis", "head", "right_thigh", "left_thigh")
_SELF_COLLISION_GROUPS = (
    (("right_upper_arm", "right_lower_arm", "right_hand", "blade"), _TRUNK),
    (("left_lower_arm", "left_hand"), ("torso", "upper_waist", "pelvis", "right_thigh", "left_thigh")),
    (("right_shin", "right_foot"), ("left_shin", "left_foot")),
)
# Collision constraints switch on below this distance and keep this clearance.
COLLISION_DETECTION_M = 0.05
COLLISION_CLEARANCE_M = 0.005


def _collision_pairs(pm: PlayerModel, left_handed: bool) -> list[tuple[list[str], list[str]]]:
    def side(name: str) -> str:
        if not left_handed:
            return name
        return name.replace("right_", "@").replace("left_", "right_").replace("@", "left_")

    return [([pm.name(side(g)) for g in a], [pm.name(side(g)) for g in b]) for a, b in _SELF_COLLISION_GROUPS]


@cache
def _ik_model(pm: PlayerModel) -> mujoco.MjModel:
    """The player's model with elbows and knees kept off full extension (IK's comfort range) and a solid blade."""
    model = copy.deepcopy(pm.model)
    blade = model.geom(pm.name("blade")).id
    model.geom_contype[blade] = model.geom_conaffinity[blade] = 1
    for name in ("right_elbow", "left_elbow"):
        j = model.joint(pm.name(name)).id
        model.jnt_range[j, 1] = min(model.jnt_range[j, 1], -MIN_FLEXION_RAD)
    for name in ("right_knee", "left_knee"):
        j = model.joint(pm.name(name)).id
        model.jnt_range[j, 0] = max(model.jnt_range[j, 0], MIN_FLEXION_RAD / 2)
    return model


@dataclass(frozen=True)
class FrameTarget:
    """Per-frame pose targets of one body or site; `quat` None means position only."""

    name: str  # prefixed model name
    kind: str  # "body" or "site"
    pos: np.ndarray  # (T, 3), world
    quat: np.ndarray | None  # (T, 4) (w, x, y, z), world
    position_cost: float | Sequence[float]
    orientation_cost: float | Sequence[float] = 0.0
    orientation_weight: np.ndarray | None = None  # (T,) per-frame factor on orientation_cost


def solve_clip_ik(
    pm: PlayerModel,
    targets: Sequence[FrameTarget],
    posture: np.ndarray,
    posture_cost: np.ndarray,
    q_init: np.ndarray,
    fps: float,
) -> np.ndarray:
    """qpos (T, nq) at `fps` tracking the targets frame by frame, warm-started from `q_init`.

    Joint limits are hard, and so is MAX_JOINT_SPEED_RADPS after the first frame. `posture` (T, nq) is
    the prior each frame is pulled toward with per-DoF `posture_cost` (nv,).
    """
    model = _ik_model(pm)
    n = posture.shape[0]
    config = mink.Configuration(model, q_init.copy())
    tasks: list[mink.Task] = []
    for tg in targets:
        tasks.append(
            mink.FrameTask(
                tg.name,
                tg.kind,
                position_cost=tg.position_cost,
                orientation_cost=tg.orientation_cost if tg.quat is not None else 0.0,
            )
        )
    posture_task = mink.PostureTask(model, cost=posture_cost)
    tasks.append(posture_task)
    limits = [
        mink.ConfigurationLimit(model, min_distance_from_limits=LIMIT_MARGIN_RAD),
        mink.CollisionAvoidanceLimit(
            model,
            _collision_pairs(pm, pm.config.handedness == "left"),
            minimum_distance_from_collisions=COLLISION_CLEARANCE_M,
            collision_detection_distance=COLLISION_DETECTION_M,
        ),
    ]
    hinges = [
        model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
    ]
    capped = [*limits, mink.VelocityLimit(model, {name: MAX_JOINT_SPEED_RADPS for name in hinges})]
    # Each of a frame's iterations may use its share of the frame's time, so the cap holds per frame.
    dt_iter = 1.0 / (fps * ITERATIONS_PER_FRAME)
    out = np.empty((n, model.nq))
    identity = np.array([1.0, 0.0, 0.0, 0.0])
    for f in range(n):
        for task, tg in zip(tasks, targets, strict=False):
            quat = tg.quat[f] if tg.quat is not None else identity
            if tg.quat is not None and tg.orientation_weight is not None:
                task.set_orientation_cost(np.asarray(tg.orientation_cost) * tg.orientation_weight[f])
            task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3(quat), tg.pos[f]))
        posture_task.set_target(posture[f])
        if f == 0:
            for _ in range(FIRST_FRAME_ITERATIONS):
                config.integrate_inplace(
                    mink.solve_ik(config, tasks, 1.0, "daqp", DAMPING, limits=limits), 1.0
                )
        else:
            for _ in range(ITERATIONS_PER_FRAME):
                vel = mink.solve_ik(config, tasks, dt_iter, "daqp", DAMPING, limits=capped)
                config.integrate_inplace(vel, dt_iter)
        out[f] = config.q
    return out
