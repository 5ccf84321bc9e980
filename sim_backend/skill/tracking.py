"""The control law shared by the imitation env and the runtime players: PD targets from a reference.

MuJoCo's position actuators apply `kp (ctrl - q) - kv qdot`. Holding `ctrl` at the reference angle
makes the damping term fight every reference motion: at ASE's gains `kv / kp` is 0.1 s, so a 30 rad/s
swing lags by about 3 rad. Leading the target by `(kv / kp) qdot_ref` turns the law into
`kp (q_ref - q) + kv (qdot_ref - qdot)`, a PD tracker with a velocity reference (measured on the stroke
clips with zero policy action: paddle error at contact 20 -> 5 cm on backhand drives, docs/training_runs.md, "Second session").
The policy's action is an offset on top, `action_scale_rad` per unit, clipped to [-1, 1].
"""

from __future__ import annotations

import numpy as np

from sim_backend.world.humanoid import PlayerConfig, joint_gains, joint_ranges_rad


class TrackingLaw:
    """`ctrl(q_ref, qdot_ref, action)` for the 31 actuators of one player of `config`."""

    def __init__(
        self, config: PlayerConfig, action_scale_rad: float, velocity_feedforward: bool = True
    ) -> None:
        self.ranges = joint_ranges_rad(config)
        gains = joint_gains(config)
        self.lead_s = (
            np.array([g.kv_nms_per_rad / g.kp_nm_per_rad for g in gains])
            if velocity_feedforward
            else np.zeros(len(gains))
        )
        self.action_scale_rad = float(action_scale_rad)

    def ctrl(self, ref_hinges: np.ndarray, ref_hinge_vel: np.ndarray, action: np.ndarray) -> np.ndarray:
        """(..., 31) PD targets, clipped to the joint ranges (the actuators' ctrl ranges)."""
        target = ref_hinges + self.lead_s * ref_hinge_vel + self.action_scale_rad * np.clip(action, -1.0, 1.0)
        return np.clip(target, self.ranges[:, 0], self.ranges[:, 1])
