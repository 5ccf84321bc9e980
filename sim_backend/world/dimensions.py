"""Every physical dimension of the game, in one place (SI units: metres, kilograms, seconds).

World frame: z up, metres. The table's centre is at the origin in x and y; x runs along the
table's length (player 0 stands at negative x, player 1 at positive x), y across it. The playing
surface is the plane z = TABLE.surface_z_m.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TableDims:
    """ITTF table: 2.74 x 1.525 m, playing surface 0.76 m above the floor."""

    length_m: float = 2.74
    width_m: float = 1.525
    surface_z_m: float = 0.76
    top_thickness_m: float = 0.025
    leg_inset_m: float = 0.3

    @property
    def half_length_m(self) -> float:
        return self.length_m / 2

    @property
    def half_width_m(self) -> float:
        return self.width_m / 2


@dataclass(frozen=True)
class NetDims:
    """Net 15.25 cm high, its posts 15.25 cm outside the sidelines (1.83 m long in all)."""

    height_m: float = 0.1525
    overhang_m: float = 0.1525
    thickness_m: float = 0.004
    post_radius_m: float = 0.012

    def length_m(self, table: TableDims) -> float:
        return table.width_m + 2 * self.overhang_m


@dataclass(frozen=True)
class BallDims:
    """40 mm, 2.7 g celluloid/plastic ball; a thin shell, so I = 2/3 m r^2."""

    radius_m: float = 0.020
    mass_kg: float = 0.0027

    @property
    def inertia_kgm2(self) -> float:
        return 2.0 / 3.0 * self.mass_kg * self.radius_m**2


@dataclass(frozen=True)
class PaddleDims:
    """A typical blade with rubbers: a 15 cm disc-like head and a 10 cm handle."""

    blade_radius_m: float = 0.076
    # Blade plus two sponge+rubber layers (~6 mm + 2 x 2.2 mm) .
    blade_half_thickness_m: float = 0.0052
    handle_length_m: float = 0.100
    handle_half_width_m: float = 0.0125
    handle_half_thickness_m: float = 0.012
    mass_kg: float = 0.175


@dataclass(frozen=True)
class FloorDims:
    """Playing area around the table (ITTF minimum 14 x 7 m)."""

    length_m: float = 14.0
    width_m: float = 7.0


@dataclass(frozen=True)
class AirProperties:
    """Room air at about 20 C."""

    density_kgpm3: float = 1.2
    viscosity_pas: float = 1.8e-5


GRAVITY_MPS2 = 9.81

TABLE = TableDims()
NET = NetDims()
BALL = BallDims()
PADDLE = PaddleDims()
FLOOR = FloorDims()
AIR = AirProperties()


def side_of_x(x_m: float) -> int:
    """Which player's half a point above the table belongs to: 0 for x < 0, 1 for x >= 0."""
    return 0 if x_m < 0 else 1
