"""Footwork clips: ready stance, split step, side shuffles, crossover steps and recovery to ready.

Each clip is a list of foot steps (a foot lifts, travels on an arc and plants again) and pelvis keys;
between its steps a foot is planted and does not move. The upper body holds the ready pose, the
paddle carried in front of the body with the pelvis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_backend.world.humanoid import ready_pose
from training.motions.curves import keyframes, minimum_jerk, quat_multiply
from training.motions.kinematics import PlayerModel
from training.motions.plan import FPS, MotionPlan, ready_frame
from training.motions.stroke_templates import TEMPLATES

HOLD_S = 0.15
STEP_HEIGHT_M = 0.06
SHUFFLE_M = 0.35
CROSSOVER_M = 0.80


@dataclass(frozen=True)
class Step:
    """One foot's step: lift at `start_s`, plant at `end_s` displaced by `delta_m` (x, y) with yaw `yaw_rad`."""

    foot: int  # 0 right, 1 left
    start_s: float
    end_s: float
    delta_m: tuple[float, float]
    via_m: tuple[float, float] = (
        0.0,
        0.0,
    )  # sideways detour at mid-step (crossing in front of the other foot)
    height_m: float = STEP_HEIGHT_M
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class FootworkSpec:
    """A footwork clip: steps, pelvis offset keys (t, (dx, dy, dz)) and pelvis yaw keys (t, rad)."""

    name: str
    duration_s: float
    steps: tuple[Step, ...]
    pelvis_keys: tuple[tuple[float, tuple[float, float, float]], ...]
    yaw_keys: tuple[tuple[float, float], ...] = ()  # none: the pelvis keeps facing the table
    start_feet_m: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 0.0), (0.0, 0.0))


def _side(sign: float, lead: int) -> tuple[Step, ...]:
    """A shuffle: the lead foot steps out, the trail foot follows, never crossing."""
    d = (0.0, sign * SHUFFLE_M)
    return (Step(lead, HOLD_S, HOLD_S + 0.22, d), Step(1 - lead, HOLD_S + 0.2, HOLD_S + 0.42, d))


def _crossover(sign: float) -> tuple[Step, ...]:
    """The far foot crosses in front of the near one, the near foot steps on, the far one squares up."""
    far, near = (1, 0) if sign < 0 else (0, 1)
    return (
        Step(far, HOLD_S, HOLD_S + 0.3, (0.24, sign * 0.42), via_m=(0.16, 0.0), yaw_rad=sign * 0.5),
        Step(near, HOLD_S + 0.26, HOLD_S + 0.52, (0.0, sign * CROSSOVER_M)),
        Step(far, HOLD_S + 0.5, HOLD_S + 0.72, (-0.24, sign * (CROSSOVER_M - 0.42)), yaw_rad=-sign * 0.5),
    )


def footwork_specs() -> list[FootworkSpec]:
    """All footwork clips of the library."""
    h = HOLD_S
    fh = TEMPLATES["forehand_drive"]
    return [
        # Ready: a light bounce on the balls of the feet, knees springing.
        FootworkSpec(
            "ready",
            1.2,
            (),
            (
                (0.0, (0, 0, 0)),
                (0.3, (0, 0, -0.015)),
                (0.6, (0, 0, 0)),
                (0.9, (0, 0, -0.015)),
                (1.2, (0, 0, 0)),
            ),
        ),
        # Split step: load, a small hop as the opponent strikes, land wider and absorb.
        FootworkSpec(
            "split_step",
            1.0,
            (
                Step(0, h + 0.14, h + 0.30, (0.0, -0.03), height_m=0.03),
                Step(1, h + 0.14, h + 0.30, (0.0, 0.03), height_m=0.03),
            ),
            (
                (0.0, (0, 0, 0)),
                (h, (0, 0, 0)),
                (h + 0.14, (0, 0, -0.04)),
                (h + 0.22, (0, 0, 0.02)),
                (h + 0.36, (0, 0, -0.05)),
                (1.0, (0, 0, 0)),
            ),
        ),
        FootworkSpec(
            "shuffle_left",
            0.8,
            _side(1.0, 1),
            ((0.0, (0, 0, 0)), (h, (0, 0, 0)), (h + 0.42, (0, SHUFFLE_M, -0.03)), (0.8, (0, SHUFFLE_M, 0))),
        ),
        FootworkSpec(
            "shuffle_right",
            0.8,
            _side(-1.0, 0),
            ((0.0, (0, 0, 0)), (h, (0, 0, 0)), (h + 0.42, (0, -SHUFFLE_M, -0.03)), (0.8, (0, -SHUFFLE_M, 0))),
        ),
        FootworkSpec(
            "crossover_left",
            1.1,
            _crossover(1.0),
            (
                (0.0, (0, 0, 0)),
                (h, (0, 0, 0)),
                (h + 0.72, (0, CROSSOVER_M, -0.03)),
                (1.1, (0, CROSSOVER_M, 0)),
            ),
            ((0.0, 0.0), (h, 0.0), (h + 0.3, 0.6), (h + 0.72, 0.0), (1.1, 0.0)),
        ),
        FootworkSpec(
            "crossover_right",
            1.1,
            _crossover(-1.0),
            (
                (0.0, (0, 0, 0)),
                (h, (0, 0, 0)),
                (h + 0.72, (0, -CROSSOVER_M, -0.03)),
                (1.1, (0, -CROSSOVER_M, 0)),
            ),
            ((0.0, 0.0), (h, 0.0), (h + 0.3, -0.6), (h + 0.72, 0.0), (1.1, 0.0)),
        ),
        # Recovery: from the forehand stance (right foot back) the right foot steps up to the ready stance.
        FootworkSpec(
            "recovery",
            0.8,
            (Step(0, h, h + 0.3, (-fh.right_foot_m[0], -fh.right_foot_m[1]), yaw_rad=-fh.foot_yaw_rad[0]),),
            (
                (0.0, (fh.right_foot_m[0] / 2, fh.right_foot_m[1] / 2, -0.02)),
                (h, (fh.right_foot_m[0] / 2, 0.0, -0.02)),
                (h + 0.4, (0, 0, 0)),
                (0.8, (0, 0, 0)),
            ),
            ((0.0, fh.foot_yaw_rad[0] / 2), (h, fh.foot_yaw_rad[0] / 2), (h + 0.4, 0.0), (0.8, 0.0)),
            start_feet_m=(fh.right_foot_m, (0.0, 0.0)),
        ),
    ]


def _yaw_quat(yaw: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=-1)


def plan_footwork(pm: PlayerModel, spec: FootworkSpec) -> MotionPlan:
    """Per-frame targets of a footwork clip."""
    ready = ready_frame(pm)
    n = round(spec.duration_s * FPS) + 1
    t = np.arange(n) / FPS
    foot_pos = np.repeat(ready.foot_pos[None], n, axis=0)
    foot_yaw = np.zeros((n, 2))
    for i, (dx, dy) in enumerate(spec.start_feet_m):
        foot_pos[:, i, :2] += (dx, dy)
    foot_yaw[:, 0] = (
        0.0 if spec.start_feet_m[0] == (0.0, 0.0) else -sum(s.yaw_rad for s in spec.steps if s.foot == 0)
    )
    contact = np.ones((n, 2), dtype=bool)
    for s in spec.steps:
        phase = np.clip((t - s.start_s) / (s.end_s - s.start_s), 0.0, 1.0)
        w = minimum_jerk(phase)
        after = t >= s.start_s
        lift = np.sin(np.pi * phase) * s.height_m
        detour = np.sin(np.pi * phase)[:, None] * np.asarray(s.via_m)
        foot_pos[after, s.foot, :2] += (w[:, None] * np.asarray(s.delta_m) + detour)[after]
        foot_pos[:, s.foot, 2] += lift
        foot_yaw[after, s.foot] += (w * s.yaw_rad)[after]
        contact[(t > s.start_s) & (t < s.end_s), s.foot] = False
    foot_quat = _yaw_quat(foot_yaw)

    times, offsets = zip(*spec.pelvis_keys, strict=True)
    pelvis_pos = ready.pelvis_pos + keyframes(times, offsets, t)
    if spec.yaw_keys:
        yaw_t, yaw_v = zip(*spec.yaw_keys, strict=True)
        yaw = keyframes(yaw_t, yaw_v, t)
    else:
        yaw = np.zeros(n)
    turn = _yaw_quat(yaw)
    pelvis_quat = quat_multiply(turn, ready.pelvis_quat)
    # The paddle rides with the pelvis: its ready offset turned by the pelvis yaw.
    offset = ready.paddle_pos - ready.pelvis_pos
    c, s_ = np.cos(yaw), np.sin(yaw)
    paddle_pos = pelvis_pos + np.stack(
        [c * offset[0] - s_ * offset[1], s_ * offset[0] + c * offset[1], np.full(n, offset[2])], 1
    )
    paddle_quat = quat_multiply(turn, ready.paddle_quat)
    posture = np.repeat(ready_pose(pm.config)[None], n, axis=0)
    return MotionPlan(
        skill=spec.name,
        pelvis_pos=pelvis_pos,
        pelvis_quat=pelvis_quat,
        foot_pos=foot_pos,
        foot_quat=foot_quat,
        paddle_pos=paddle_pos,
        paddle_quat=paddle_quat,
        posture=posture,
        foot_contact=contact,
        contact_frame=-1,
        params={"name": spec.name, "duration_s": spec.duration_s, "steps": [s.__dict__ for s in spec.steps]},
        paddle_orientation_weight=np.full(n, 0.5),
    )
