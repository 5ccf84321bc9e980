"""The paddle as an MjSpec part, shared by the humanoid's hand and the floating-paddle player.

Paddle frame (a contract: recordings, the planner and the add-on use it):
  origin at the centre of the blade, local +z the blade normal out of the forehand (red) face,
  local +x along the blade from the handle toward the tip, y = z x x. The handle extends along -x.
"""

from __future__ import annotations

import mujoco

from sim_backend.world.dimensions import PADDLE, PaddleDims

FOREHAND_RGBA = (0.75, 0.08, 0.08, 1.0)
BACKHAND_RGBA = (0.05, 0.05, 0.05, 1.0)
WOOD_RGBA = (0.78, 0.6, 0.38, 1.0)

BLADE_GEOM = "blade"


def add_paddle(
    parent: mujoco.MjsBody,
    prefix: str,
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0),
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
    dims: PaddleDims = PADDLE,
    collide: bool = True,
) -> mujoco.MjsSite:
    """Add blade, rubbers and handle geoms to `parent` and a site `{prefix}paddle` at the blade centre.

    `pos`/`quat` place the paddle frame in the parent's frame. The blade is one collision
    cylinder; the coloured rubber faces and the handle are visual only (contype 0). Returns the site.
    """
    frame = parent.add_frame(pos=list(pos), quat=list(quat))
    r = dims.blade_radius_m
    h = dims.blade_half_thickness_m
    frame.add_geom(
        name=f"{prefix}{BLADE_GEOM}",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[r, h, 0],
        mass=dims.mass_kg * 0.8,
        rgba=list(WOOD_RGBA),
        contype=1 if collide else 0,
        conaffinity=1 if collide else 0,
        group=1,
    )
    for sign, rgba, name in ((1.0, FOREHAND_RGBA, "forehand"), (-1.0, BACKHAND_RGBA, "backhand")):
        frame.add_geom(
            name=f"{prefix}{name}_rubber",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[r * 0.995, 0.0005, 0],
            pos=[0, 0, sign * h],
            mass=0.0,
            density=0.0,
            rgba=list(rgba),
            contype=0,
            conaffinity=0,
            group=2,
        )
    frame.add_geom(
        name=f"{prefix}handle",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[dims.handle_length_m / 2, dims.handle_half_width_m, dims.handle_half_thickness_m],
        pos=[-(r + dims.handle_length_m / 2) + 0.005, 0, 0],
        mass=dims.mass_kg * 0.2,
        rgba=list(WOOD_RGBA),
        contype=0,
        conaffinity=0,
        group=2,
    )
    site = frame.add_site(name=f"{prefix}paddle", size=[0.01, 0.01, 0.01])
    return site
