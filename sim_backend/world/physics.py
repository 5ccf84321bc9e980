"""The ball's aerodynamic and contact parameters (numbers only: no MuJoCo, so settings and the flight
predictor can be read without it)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields


@dataclass(frozen=True)
class BallPhysics:
    """Aerodynamic and contact parameters of the ball (see docs/physics.md for the model)."""

    timestep_s: float = 1.0 / 1200.0
    drag_coefficient: float = 0.45
    # MuJoCo's Magnus coefficient C_M; its added-mass term cancels 1/2, so lift = rho V (C_M - 1/2) w x v.
    magnus_coefficient: float = 0.875
    angular_drag_coefficient: float = 0.075
    table_restitution: float = 0.915
    table_friction: float = 0.25
    paddle_restitution: float = 0.85
    paddle_friction: float = 0.35
    net_restitution: float = 0.15
    net_friction: float = 0.4
    floor_restitution: float = 0.75
    floor_friction: float = 0.4
    speculative: bool = True

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool):
                continue
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"BallPhysics.{f.name} must be a finite non-negative number, got {value!r}")
        if not 0 < self.timestep_s <= 0.002:
            raise ValueError(
                f"BallPhysics.timestep_s must be in (0, 2 ms] for ball contacts, got {self.timestep_s}"
            )
        for name in ("table_restitution", "paddle_restitution", "net_restitution", "floor_restitution"):
            if getattr(self, name) > 1:
                raise ValueError(f"BallPhysics.{name} must be at most 1, got {getattr(self, name)}")

    @property
    def lift_coefficient(self) -> float:
        """Net Magnus coefficient k in F = k rho V (w x v), after MuJoCo's added-mass term."""
        return self.magnus_coefficient - 0.5
