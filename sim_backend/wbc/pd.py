"""Joint torques as the PD actuators' targets: what the learned tracker's action (a PD target per hinge) must be
for its body to do what a torque-controlled body does, the whole-body controller's torques expressed in the
tracker's action space (the labels a distillation of that controller into the tracker learns from).

MuJoCo's position actuator pushes kp (target - q) - kv qdot. Under the implicit integrators (the body world
runs `implicitfast`) the damping acts on the step's end velocity, which adds kv h qacc of resistance; the target
that gives torque `tau` and acceleration `qacc` over the next step is

    target = q + (tau + kv qdot + kv h qacc) / kp.
"""

from __future__ import annotations

import mujoco
import numpy as np

_IMPLICIT = (int(mujoco.mjtIntegrator.mjINT_IMPLICIT), int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST))


def pd_targets(model: mujoco.MjModel, actuator_ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray,
               tau: np.ndarray, qacc: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    """The targets of the position actuators `actuator_ids` (each on one hinge) that apply `tau` on their
    hinges at state (`qpos`, `qvel`) while the hinges accelerate at `qacc` (one entry per actuator; None:
    zero, exact only for the explicit integrators)."""
    ids = np.asarray(actuator_ids)
    kp = model.actuator_gainprm[ids, 0]
    if not np.allclose(model.actuator_biasprm[ids, 1], -kp):
        raise ValueError("pd_targets needs position actuators (bias -kp q - kv qdot)")
    kv = -model.actuator_biasprm[ids, 2]
    joints = model.actuator_trnid[ids, 0]
    q = np.asarray(qpos)[model.jnt_qposadr[joints]]
    qd = np.asarray(qvel)[model.jnt_dofadr[joints]]
    push = np.asarray(tau, float) + kv * qd
    if qacc is not None and int(model.opt.integrator) in _IMPLICIT:
        push = push + kv * model.opt.timestep * np.asarray(qacc, float)
    return q + push / kp
