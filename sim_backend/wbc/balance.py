"""The balance plan: where the centre of mass goes over the next second, from the contact schedule.

A linear inverted pendulum of the body's CoM height: c'' = omega^2 (c - p), p the centre of pressure.
The schedule of steps fixes where p may be: between the soles in double support (moving to the stance
foot during each `shift_s`), on the stance sole's centre during a swing, on the new stance's centre
after the last landing. The divergent component xi = c + c'/omega is solved backward from rest at the
end (xi = p), and tracked with feed-forward: p_cmd = p_ref + (1 + k / omega)(xi - xi_ref),
c'' = omega^2 (c - p_cmd).
"""

from __future__ import annotations

import math

import numpy as np

from sim_backend.wbc.footsteps import FootStep
from sim_backend.world.dimensions import GRAVITY_MPS2

DCM_GAIN = 3.0  # 1/s


class BalancePlan:
    """The CoM plan over a list of steps, on a time grid from `t0_s` to the end of the last step plus `hold_s`."""

    def __init__(self, t0_s: float, feet_now: np.ndarray, steps: list[FootStep], com_height_m: float,
                 shift_s: float, hold_s: float = 0.6, dt_s: float = 1 / 240) -> None:  # fmt: skip
        self.t0 = t0_s
        self.dt = dt_s
        self.height = com_height_m
        self.omega = math.sqrt(GRAVITY_MPS2 / com_height_m)
        t_end = (steps[-1].t_land_s if steps else t0_s) + hold_s
        n = max(int(math.ceil((t_end - t0_s) / dt_s)) + 1, 2)
        self.t = t0_s + dt_s * np.arange(n)
        self.p = np.array([self._pressure(t, feet_now, steps, shift_s) for t in self.t])
        xi = np.zeros_like(self.p)
        xi[-1] = self.p[-1]
        decay = math.exp(-self.omega * dt_s)
        for k in range(n - 2, -1, -1):
            # Over one step with p held: xi_k = p_k + (xi_{k+1} - p_k) e^{-omega dt}.
            xi[k] = self.p[k] + (xi[k + 1] - self.p[k]) * decay
        self.xi = xi

    @staticmethod
    def _pressure(t: float, feet: np.ndarray, steps: list[FootStep], shift_s: float) -> np.ndarray:
        where = np.array(feet, float)[:, 0:2]
        for s in steps:
            stance = where[1 - s.foot]
            centre = where.mean(axis=0)
            shift = shift_s if s.shift_s is None else s.shift_s
            t_shift = s.t_lift_s - shift
            if t < t_shift:
                return centre
            if t < s.t_lift_s:
                u = (t - t_shift) / shift
                return (1 - u) * centre + u * stance
            if t < s.t_land_s:
                return stance
            where[s.foot] = s.end[0:2]
            # After landing, the pressure moves back toward the middle during the next step's shift.
        return where.mean(axis=0)

    def reference(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(p_ref, xi_ref) at `t_s` (held at the ends of the grid)."""
        k = int(np.clip(round((t_s - self.t0) / self.dt), 0, len(self.t) - 1))
        return self.p[k], self.xi[k]

    def com_acceleration(self, t_s: float, com: np.ndarray, com_vel: np.ndarray) -> np.ndarray:
        """The CoM acceleration (x, y) that tracks the plan from the measured CoM state."""
        p_ref, xi_ref = self.reference(t_s)
        xi = com[0:2] + com_vel[0:2] / self.omega
        p_cmd = p_ref + (1.0 + DCM_GAIN / self.omega) * (xi - xi_ref)
        return self.omega**2 * (com[0:2] - p_cmd)
