"""Torques as PD targets (sim_backend.wbc.pd): the learned tracker's actuators given those targets push what a
torque-driven body is pushed, and, under the body world's implicit integrator, the body moves as it does."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sim_backend.wbc.pd import pd_targets
from sim_backend.world.body_world import READY_KEY, build_body_world
from sim_backend.world.humanoid import PlayerConfig


def _worlds():
    motor, pd = (
        build_body_world([PlayerConfig()], motors=[True]),
        build_body_world([PlayerConfig()], motors=[False]),
    )
    return motor.model, motor.players[0], pd.model, pd.players[0]


def _state(m, lift_m: float, seed: int):
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(READY_KEY).id)
    d.qpos[2] += lift_m  # the first body's root height
    d.qvel[:] = np.random.default_rng(seed).normal(0.0, 0.3, m.nv)
    return d


def test_the_targets_push_the_torques_by_the_pd_law() -> None:
    _, _, pm, pp = _worlds()
    d = _state(pm, 0.0, 0)
    tau = np.random.default_rng(1).uniform(-5.0, 5.0, len(pp.actuator_ids))
    c = pd_targets(pm, pp.actuator_ids, d.qpos, d.qvel, tau)
    # By hand: MuJoCo's position actuator pushes kp (c - q) - kv qdot (gain kp, bias -kp q - kv qdot).
    kp = pm.actuator_gainprm[pp.actuator_ids, 0]
    kv = -pm.actuator_biasprm[pp.actuator_ids, 2]
    joints = pm.actuator_trnid[pp.actuator_ids, 0]
    q, qd = d.qpos[pm.jnt_qposadr[joints]], d.qvel[pm.jnt_dofadr[joints]]
    assert np.allclose(kp * (c - q) - kv * qd, tau, atol=1e-9)
    d.ctrl[pp.actuator_ids] = c
    mujoco.mj_forward(pm, d)
    assert np.allclose(d.actuator_force[pp.actuator_ids], tau, atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_body_in_the_air_on_pd_targets_moves_as_the_torque_driven_one(seed) -> None:
    mm, mp, pm, pp = _worlds()
    dm, dp = _state(mm, 1.0, seed), _state(pm, 1.0, seed)  # a metre up: no contact
    tau = np.random.default_rng(10 + seed).uniform(-5.0, 5.0, len(mp.actuator_ids))
    dm.ctrl[mp.actuator_ids] = tau
    mujoco.mj_forward(mm, dm)
    assert dm.ncon == 0
    joints = mm.actuator_trnid[mp.actuator_ids, 0]
    qacc = dm.qacc[mm.jnt_dofadr[joints]].copy()
    explicit = pd_targets(pm, pp.actuator_ids, dp.qpos, dp.qvel, tau)
    dp.ctrl[pp.actuator_ids] = pd_targets(pm, pp.actuator_ids, dp.qpos, dp.qvel, tau, qacc)
    lo, hi = pm.actuator_ctrlrange[pp.actuator_ids].T
    assert np.all((dp.ctrl[pp.actuator_ids] > lo) & (dp.ctrl[pp.actuator_ids] < hi))  # no target clamped
    dq = mujoco.MjData(pm)
    dq.qpos[:], dq.qvel[:] = dp.qpos, dp.qvel
    dq.ctrl[pp.actuator_ids] = explicit
    for m, d in ((mm, dm), (pm, dp), (pm, dq)):
        mujoco.mj_step(m, d)
    assert np.allclose(dp.qvel, dm.qvel, atol=1e-8)
    # Without the implicit damping's share (kv h qacc) the PD body lags the torque-driven one.
    assert np.max(np.abs(dq.qvel - dm.qvel)) > 1e-3
