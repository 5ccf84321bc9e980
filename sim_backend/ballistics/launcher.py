"""A ball launcher for drills: random balls that land on the receiver's court, as the paper launches them.

Each ball starts behind the far end line, carries a random mix of topspin/backspin and sidespin,
and is aimed (drag and Magnus included, by shooting with sim_backend.ballistics.flight) at a random landing
point on the receiver's half within the given ranges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from sim_backend.ballistics.flight import Aero, BallState, landing
from sim_backend.ballistics.planner import ballistic_velocity, side_sign
from sim_backend.world.dimensions import TABLE
from sim_backend.world.physics import BallPhysics


@dataclass(frozen=True)
class LaunchSpec:
    """Ranges of launched balls, in the receiver's frame: depth is measured from the net toward the receiver."""

    start_depth_m: tuple[float, float] = (1.6, 2.0)  # behind the net on the launcher's side
    start_y_m: tuple[float, float] = (-0.5, 0.5)
    start_height_m: tuple[float, float] = (0.9, 1.2)
    landing_depth_m: tuple[float, float] = (0.35, 1.15)  # from the net on the receiver's side
    landing_y_m: tuple[float, float] = (-0.6, 0.6)
    speed_mps: tuple[float, float] = (4.0, 10.0)  # horizontal speed
    topspin_radps: tuple[float, float] = (-150.0, 150.0)  # + topspin, - backspin
    sidespin_radps: tuple[float, float] = (-60.0, 60.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            lo, hi = getattr(self, f.name)
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
                raise ValueError(f"LaunchSpec.{f.name} must be a finite (low, high) range, got {(lo, hi)}")
        if self.speed_mps[0] <= 0:
            raise ValueError(f"LaunchSpec.speed_mps must be positive, got {self.speed_mps}")
        if self.landing_depth_m[0] <= 0 or self.landing_depth_m[1] > TABLE.half_length_m:
            raise ValueError(
                f"LaunchSpec.landing_depth_m {self.landing_depth_m} must lie on the court (0, {TABLE.half_length_m}]"
            )
        if max(abs(v) for v in self.landing_y_m) > TABLE.half_width_m:
            raise ValueError(
                f"LaunchSpec.landing_y_m {self.landing_y_m} is off the table (|y| <= {TABLE.half_width_m})"
            )


HARD_LAUNCH = LaunchSpec(
    start_height_m=(1.0, 1.4),
    speed_mps=(8.0, 14.0),
    topspin_radps=(0.0, 350.0),
    sidespin_radps=(-120.0, 120.0),
)


@dataclass(frozen=True)
class Launch:
    """One launched ball and where it was aimed."""

    pos: tuple[float, float, float]
    vel: tuple[float, float, float]
    spin: tuple[float, float, float]
    landing_xy: tuple[float, float]


class BallLauncher:
    """Draws launches toward `receiver` from a seeded generator."""

    def __init__(
        self, receiver: int = 0, spec: LaunchSpec = LaunchSpec(), physics: BallPhysics = BallPhysics()
    ):
        self.receiver = receiver
        self.spec = spec
        self.aero = Aero.from_physics(physics)

    def sample(self, rng: np.random.Generator) -> Launch:
        """A launch whose modelled flight clears the net by 4 cm and lands on the drawn point."""
        # Only ~13 % of HARD_LAUNCH draws pass (40 % of the default's): 50 tries failed once in ~1000 samples.
        for _ in range(200):
            launch = self._draw(rng)
            if launch is not None:
                return launch
        raise ValueError(f"LaunchSpec {self.spec} gives no ball that clears the net and lands on the court")

    def _draw(self, rng: np.random.Generator) -> Launch | None:
        s = self.spec
        toward = side_sign(self.receiver)  # receiver's half has this sign of x
        u = lambda r: float(rng.uniform(*r))  # noqa: E731
        start = (-toward * u(s.start_depth_m), u(s.start_y_m), u(s.start_height_m))
        target = (toward * u(s.landing_depth_m), u(s.landing_y_m), TABLE.surface_z_m)
        speed = u(s.speed_mps)
        top, side = u(s.topspin_radps), u(s.sidespin_radps)
        dx, dy = target[0] - start[0], target[1] - start[1]
        flight_s = math.hypot(dx, dy) / speed
        # Topspin turns the ball's top forward: about z x h for horizontal flight direction h.
        hx, hy = dx / math.hypot(dx, dy), dy / math.hypot(dx, dy)
        spin = (-top * hy, top * hx, side)
        aim = target
        for _ in range(6):
            vel = ballistic_velocity(start, aim, flight_s)
            land, clearance = landing(BallState(0.0, start, vel, spin), aero=self.aero)
            if land is None:
                return None
            ex, ey = target[0] - land.pos[0], target[1] - land.pos[1]
            if math.hypot(ex, ey) < 0.005:
                break
            aim = (aim[0] + ex, aim[1] + ey, aim[2])
        # Accept at most 1 cm of modelled miss: the simulator adds up to ~6 mm (RK2 model vs substeps), and
        # the 2 cm accepted before let ~2 % of launches land over 2 cm from the drawn point.
        if clearance < 0.04 or math.hypot(ex, ey) > 0.01:
            return None
        return Launch(start, vel, spin, (target[0], target[1]))
