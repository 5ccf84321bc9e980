"""The arena as an MjSpec part: floor, ITTF table with legs, net with posts.

All dimensions come from sim_backend.world.dimensions. The parts are static geoms of the world body;
which of them the ball collides with, and how, is decided by the scene that composes them
(explicit contact pairs in sim_backend.world.ball_world).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco

from sim_backend.world.dimensions import FLOOR, NET, TABLE, FloorDims, NetDims, TableDims

TABLE_RGBA = (0.05, 0.22, 0.45, 1.0)
LINE_RGBA = (0.95, 0.95, 0.95, 1.0)
NET_RGBA = (0.9, 0.9, 0.9, 0.7)
LEG_RGBA = (0.15, 0.15, 0.15, 1.0)
FLOOR_RGBA = (0.45, 0.18, 0.12, 1.0)

TABLE_GEOM = "table_top"
NET_GEOM = "net"
POST_GEOMS = ("net_post_left", "net_post_right")
FLOOR_GEOM = "floor"


@dataclass(frozen=True)
class ArenaGeoms:
    """Names of the arena geoms the ball can touch."""

    table: str = TABLE_GEOM
    net: str = NET_GEOM
    posts: tuple[str, str] = POST_GEOMS
    floor: str = FLOOR_GEOM


def _static(contype: int) -> dict:
    return {"contype": contype, "conaffinity": contype}


def add_arena(
    spec: mujoco.MjSpec,
    table: TableDims = TABLE,
    net: NetDims = NET,
    floor: FloorDims = FLOOR,
    collide: bool = False,
    lines: bool = True,
) -> ArenaGeoms:
    """Add floor, table (top, white lines, legs) and net (mesh panel, posts) to `spec`'s world body.

    With `collide=False` the geoms take part only in explicit contact pairs.
    """
    world = spec.worldbody
    c = 1 if collide else 0
    world.add_geom(
        name=FLOOR_GEOM,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[floor.length_m / 2, floor.width_m / 2, 0.1],
        rgba=list(FLOOR_RGBA),
        **_static(c),
    )
    top_half_z = table.top_thickness_m / 2
    world.add_geom(
        name=TABLE_GEOM,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[table.half_length_m, table.half_width_m, top_half_z],
        pos=[0, 0, table.surface_z_m - top_half_z],
        rgba=list(TABLE_RGBA),
        **_static(c),
    )
    if lines:
        # White 2 cm edge lines and the 3 mm centre line, drawn just above the top, visual only.
        w, z = 0.01, table.surface_z_m + 0.0002
        line = {"type": mujoco.mjtGeom.mjGEOM_BOX, "rgba": list(LINE_RGBA), "group": 2, **_static(0)}
        for sign in (-1, 1):
            world.add_geom(
                name=f"line_side_{'l' if sign < 0 else 'r'}",
                size=[table.half_length_m, w, 0.0001],
                pos=[0, sign * (table.half_width_m - w), z],
                **line,
            )
            world.add_geom(
                name=f"line_end_{'0' if sign < 0 else '1'}",
                size=[w, table.half_width_m, 0.0001],
                pos=[sign * (table.half_length_m - w), 0, z],
                **line,
            )
        world.add_geom(name="line_centre", size=[table.half_length_m, 0.0015, 0.0001], pos=[0, 0, z], **line)
    leg_half = (table.surface_z_m - table.top_thickness_m) / 2
    for ix in (-1, 1):
        for iy in (-1, 1):
            world.add_geom(
                name=f"table_leg_{'m' if ix < 0 else 'p'}{'m' if iy < 0 else 'p'}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[0.025, 0.025, leg_half],
                pos=[
                    ix * (table.half_length_m - table.leg_inset_m),
                    iy * (table.half_width_m - 0.1),
                    leg_half,
                ],
                rgba=list(LEG_RGBA),
                group=2,
                **_static(0),
            )
    net_half_y = net.length_m(table) / 2
    world.add_geom(
        name=NET_GEOM,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[net.thickness_m / 2, net_half_y, net.height_m / 2],
        pos=[0, 0, table.surface_z_m + net.height_m / 2],
        rgba=list(NET_RGBA),
        **_static(c),
    )
    for name, sign in zip(POST_GEOMS, (-1, 1), strict=True):
        world.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[net.post_radius_m, net.height_m / 2, 0],
            pos=[0, sign * (net_half_y + net.post_radius_m), table.surface_z_m + net.height_m / 2],
            rgba=list(LEG_RGBA),
            **_static(c),
        )
    return ArenaGeoms()
