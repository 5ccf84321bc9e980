"""One humanoid on the whole-body controller, step by step: what it tracks now (a clip sample, a paddle
goal, which feet are planted, where a swing foot goes, where the centre of mass goes) becomes tasks, the
QP turns them into torques, and a step without a solution holds the body safely and says so."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from sim_backend.wbc import tasks as T
from sim_backend.wbc.qp import InverseDynamicsQP, QPConfig, Solution
from sim_backend.wbc.track import TrackSample
from sim_backend.world.body_world import PlayerIndex
from sim_backend.world.humanoid import joint_gains


@dataclass
class SwingGoal:
    """A swing foot's pose and motion now (world)."""

    pos: np.ndarray
    rot: np.ndarray
    vel: np.ndarray
    acc: np.ndarray


@dataclass
class Command:
    """What the body tracks at one step."""

    sample: TrackSample  # posture, pelvis, and the paddle outside contact windows
    planted: tuple[bool, bool] = (True, True)  # right, left
    paddle: T.PaddleGoal | None = None  # the paddle's goal (None: the sample's paddle)
    paddle_weight: float = 0.01
    swing: dict[int, SwingGoal] = field(default_factory=dict)
    com: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # pos, vel, acc (None: the sample's)
    # The balance plan, if any: (measured CoM, its velocity) -> (pos, vel, acc) goal, called after begin().
    com_plan: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None
    # In double support, the capture point kept inside the present support polygon (QPConfig.capture_*).
    capture: bool = True


@dataclass
class StepLog:
    """What a step did, for the reports and the tests."""

    t_s: float
    status: str
    solution: Solution


class BodyController:
    """Torques for one player of a body world on motor actuators, one QP per body step."""

    def __init__(self, model: mujoco.MjModel, player: PlayerIndex, weights: T.TaskWeights = T.TaskWeights(),
                 qp: QPConfig = QPConfig(), forward: bool = True) -> None:  # fmt: skip
        """`forward`: run mj_forward at each step; False where the caller leaves the position and velocity
        stages current (BodyGroup.step's mj_step1), which saves one pass of the model per body step."""
        if (
            model.actuator_gaintype[player.actuator_ids[0]] != mujoco.mjtGain.mjGAIN_FIXED
            or model.actuator_biastype[player.actuator_ids[0]] != mujoco.mjtBias.mjBIAS_NONE
        ):
            raise ValueError(
                "the whole-body controller needs the player on motor actuators (build_body_world(motors=...))"
            )
        self.model = model
        self.p = player
        self.w = weights
        self.forward = forward
        self._root_rot = np.zeros(9)
        self.qp = InverseDynamicsQP(model, player, qp)
        self.failures = 0
        self.last: StepLog | None = None
        self.hold_qpos: np.ndarray | None = None
        gains = joint_gains(player.config)
        self.hold_kp = np.array([g.kp_nm_per_rad for g in gains])
        self.hold_kd = np.array([g.kv_nms_per_rad for g in gains])

    def step(self, t_s: float, data: mujoco.MjData, cmd: Command) -> StepLog:
        """Solve this step's QP from the current state (mj_forward first, with `forward`) and write the torques."""
        qp, w = self.qp, self.w
        if not math.isfinite(float(data.qpos.sum() + data.qvel.sum())):  # a NaN or inf anywhere
            # A diverged state (the match voids the point): no QP on NaN (the solver would not return).
            data.ctrl[self.p.actuator_ids] = 0.0
            self.failures += 1
            self.last = StepLog(t_s, "no solution (the state is not finite)", self.qp.empty())
            return self.last
        if self.forward:
            mujoco.mj_forward(self.model, data)
        qp.begin(data)
        s = cmd.sample
        com = cmd.com_plan(*qp.com(data)) if cmd.com_plan else (cmd.com or (s.com, s.com_vel, s.com_acc))
        mujoco.mju_quat2Mat(self._root_rot, s.qpos[3:7])
        root_rot = self._root_rot.reshape(3, 3)
        tasks = [
            T.paddle_task(
                qp, data, cmd.paddle or T.paddle_goal_of(s), cmd.paddle_weight, w.paddle_gains, w.paddle_spin
            ),
            T.com_task(qp, data, *com, w.com, w.com_gains, w.com_height_scale, w.com_band_m),
            T.angular_momentum_task(qp, data, w.angular_momentum, w.momentum_damping_per_s),
            T.pelvis_task(qp, data, root_rot, root_rot @ s.qvel[3:6], w.pelvis, w.pelvis_gains),
            T.posture_task(qp, data, s.qpos[7:], s.qvel[6:], s.qacc[6:], w.posture, w.posture_gains),
        ]
        for foot, goal in cmd.swing.items():
            tasks.append(
                T.foot_task(
                    qp, data, foot, goal.pos, goal.rot, goal.vel, goal.acc, w.swing_foot, w.foot_gains
                )
            )
        sol = qp.solve(data, cmd.planted, tasks, capture=cmd.capture)
        if sol.status.startswith("no solution"):
            self.failures += 1
            data.ctrl[self.p.actuator_ids] = self.safe_hold(data)
        else:
            self.hold_qpos = None
            data.ctrl[self.p.actuator_ids] = sol.tau
        self.last = StepLog(t_s, sol.status, sol)
        return self.last

    def safe_hold(self, data: mujoco.MjData) -> np.ndarray:
        """Joint torques that hold the present pose stiffly (PD at ASE's gains), within the limits."""
        q, qd = data.qpos[self.p.joint_qpos], data.qvel[self.p.joint_qvel]
        if self.hold_qpos is None:
            self.hold_qpos = q.copy()
        return np.clip(
            self.hold_kp * (self.hold_qpos - q) - self.hold_kd * qd, -self.qp.limits, self.qp.limits
        )
