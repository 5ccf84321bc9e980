"""The body against itself: which of a player's limbs can touch its trunk or each other, how far apart
they are, and the rows that keep them apart in the whole-body QP.

Measured (docs/wbc.md): the body's own collisions are the QP's largest unmodelled force. On 100 drill
balls, 26 of the 28 balls that were not returned had a limb touching the body in the 0.3 s before the
paddle contact (the forearm on the waist or torso in forehand drives, an upper arm on the head), against
24 of the 72 returned; at those steps the paddle's acceleration was 200-340 rad/s^2 from what the QP had
solved for (its torques and foot forces were MuJoCo's), and the face reached the ball 6-13 deg off.
Switching the collisions off instead doubled the falls.

So the QP sees them: for every pair of the player's sphere and capsule geoms that MuJoCo lets collide
and that has an arm or hand in it, the gap between the two shapes (their axes' closest points, less
the radii) obeys  gap'' >= -kp (gap - margin) - kd gap'  once it is under `activation_m`.

The same rows keep the body's spheres and capsules off the solid world (the table top and the net, which
do not move; the gap is MuJoCo's `mj_geomDistance`): in humanoid rallies the players leaned their thighs
on the table's end and rested the free hand and forearm on its top, forces the QP did not know.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

LIMB_GEOMS = ("upper_arm", "lower_arm", "hand")  # name endings, after the player's prefix and side
# The solid world the body can lean on: the table top and the net (sim_backend.world.body_world).
OBSTACLES = ("table_solid", "net_solid")


@dataclass(frozen=True)
class SelfContactConfig:
    activation_m: float = 0.06  # rows only for pairs closer than this
    margin_m: float = 0.005  # the gap they keep
    kp: float = 900.0
    kd: float = 60.0
    obstacles: bool = True  # also every sphere and capsule of the body against the table and the net


@dataclass(frozen=True)
class GeomPair:
    a: int  # geom ids
    b: int


def reach(model: mujoco.MjModel) -> np.ndarray:
    """Per geom, how far a sphere or capsule reaches from its centre (radius + half-length): a pair's gap
    is at least their centres' distance less both reaches."""
    capsule = model.geom_type == int(mujoco.mjtGeom.mjGEOM_CAPSULE)
    return model.geom_size[:, 0] + np.where(capsule, model.geom_size[:, 1], 0.0)


def limb_pairs(model: mujoco.MjModel, body_ids, prefix: str) -> list[GeomPair]:
    """The pairs of the player's sphere and capsule geoms with a limb (arm, hand) in them that MuJoCo's
    collision filter lets touch: contype/conaffinity, not on one body, not body and parent, not excluded."""
    bodies = {int(b) for b in body_ids}
    shapes = (int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE))
    geoms = [
        g
        for g in range(model.ngeom)
        if int(model.geom_bodyid[g]) in bodies and int(model.geom_type[g]) in shapes
    ]
    excluded = {int(s) for s in model.exclude_signature}

    def name(g: int) -> str:
        return (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "").removeprefix(prefix)

    def limb(g: int) -> bool:
        return name(g).removeprefix("right_").removeprefix("left_") in LIMB_GEOMS

    pairs = []
    for i, a in enumerate(geoms):
        for b in geoms[i + 1 :]:
            ba, bb = int(model.geom_bodyid[a]), int(model.geom_bodyid[b])
            if not (limb(a) or limb(b)) or ba == bb:
                continue
            if int(model.body_parentid[ba]) == bb or int(model.body_parentid[bb]) == ba:
                continue
            if not (
                model.geom_contype[a] & model.geom_conaffinity[b]
                or model.geom_contype[b] & model.geom_conaffinity[a]
            ):
                continue
            if (min(ba, bb) << 16) + max(ba, bb) in excluded:
                continue
            pairs.append(GeomPair(a, b))
    return pairs


def axis_gap(
    model: mujoco.MjModel, data: mujoco.MjData, pair: GeomPair, distmax: float, fromto: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """The gap between the pair's surfaces from MuJoCo's `mj_geomDistance` (negative: overlapping; inf from
    `distmax` on, where MuJoCo stops), the unit normal from a to b, and the closest points on the two
    shapes' axes (the surface points moved back in by the radii). One C call per pair: the same from the
    axes' closest points in numpy cost 20 times more on the few near pairs of a step."""
    dist = float(mujoco.mj_geomDistance(model, data, pair.a, pair.b, distmax, fromto))
    if dist >= distmax:
        return math.inf, _UP, _UP, _UP
    on_a, on_b = fromto[0:3], fromto[3:6]
    diff = (on_b - on_a) if dist >= 0.0 else (on_a - on_b)  # overlapping: the surface points have crossed
    n = math.sqrt(float(diff @ diff))
    if n < 1e-9:  # touching: along the centres
        diff = data.geom_xpos[pair.b] - data.geom_xpos[pair.a]
        n = max(math.sqrt(float(diff @ diff)), 1e-9)
    normal = diff / n
    return (
        dist,
        normal,
        on_a - model.geom_size[pair.a, 0] * normal,
        on_b + model.geom_size[pair.b, 0] * normal,
    )


_UP = np.array([0.0, 0.0, 1.0])


def obstacle_pairs(model: mujoco.MjModel, body_ids, names: tuple[str, ...] = OBSTACLES) -> list[GeomPair]:
    """(a, b) pairs of the player's sphere and capsule geoms `a` and the world's obstacles `b` (boxes fixed
    in the world, by name; absent ones skipped) that MuJoCo's collision filter lets touch."""
    bodies = {int(b) for b in body_ids}
    shapes = (int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE))
    walls = [g for g in (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names) if g >= 0]
    return [
        GeomPair(a, b)
        for a in range(model.ngeom)
        if int(model.geom_bodyid[a]) in bodies and int(model.geom_type[a]) in shapes
        for b in walls
        if model.geom_contype[a] & model.geom_conaffinity[b]
        or model.geom_contype[b] & model.geom_conaffinity[a]
    ]


def box_bound(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray, boxes: np.ndarray,
              frames: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:  # fmt: skip
    """Per pair, the distance from geom `geoms[k]`'s centre to box `boxes[k]` (0 inside): at most the
    shapes' gap plus the geom's reach. `frames`: the boxes' centres (k, 3) and rotations (k, 3, 3) where
    the caller keeps them (boxes fixed in the world), else read from `data`."""
    centres, rots = frames or (data.geom_xpos[boxes], data.geom_xmat[boxes].reshape(-1, 3, 3))
    local = np.matmul((data.geom_xpos[geoms] - centres)[:, None, :], rots)[:, 0]  # R^T rel = rel^T R
    outside = np.maximum(np.abs(local) - model.geom_size[boxes], 0.0)
    return np.sqrt(np.sum(outside * outside, axis=1))


def obstacle_gap(model: mujoco.MjModel, data: mujoco.MjData, pair: GeomPair,
                 distmax: float = 1.0) -> tuple[float, np.ndarray, np.ndarray]:  # fmt: skip
    """MuJoCo's signed distance between the limb `pair.a` and the fixed obstacle `pair.b`
    (`mj_geomDistance`), the unit normal from the obstacle toward the limb, and the limb's nearest point."""
    fromto = np.zeros(6)
    dist = float(mujoco.mj_geomDistance(model, data, pair.a, pair.b, distmax, fromto))
    on_limb, on_wall = fromto[0:3], fromto[3:6]
    away = (on_limb - on_wall) * (1.0 if dist >= 0.0 else -1.0)
    n = float(np.linalg.norm(away))
    if n < 1e-9:  # touching: from the obstacle's point toward the limb's centre
        away = data.geom_xpos[pair.a] - on_wall
        n = max(float(np.linalg.norm(away)), 1e-9)
    return dist, away / n, on_limb.copy()
