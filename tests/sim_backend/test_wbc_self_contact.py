"""The whole-body QP keeps the limbs off the body: its gaps are MuJoCo's, and a paddle goal that pulls
the arm into the waist leaves no self-contact for MuJoCo to resolve (without the rows it does)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

from sim_backend.skill.motion_clip import load_clip
from sim_backend.wbc import tasks as T
from sim_backend.wbc.body import BodyController, Command
from sim_backend.wbc.qp import QPConfig
from sim_backend.wbc.self_contact import (
    GeomPair,
    SelfContactConfig,
    axis_gap,
    box_bound,
    limb_pairs,
    obstacle_gap,
    obstacle_pairs,
    reach,
)
from sim_backend.wbc.track import ClipTrack
from sim_backend.world.body_world import READY_KEY, build_body_world
from sim_backend.world.humanoid import PlayerConfig

MOTIONS = Path(__file__).resolve().parents[2] / "presets" / "motions"


# The hand geometry the tests check MuJoCo's distances (and so the QP's gaps) against: a sphere or capsule
# as a segment and a radius, and the closest points of two segments.


def segment(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> tuple[np.ndarray, np.ndarray, float]:
    """A sphere or capsule as its axis (two end points, equal for a sphere) and radius."""
    centre = data.geom_xpos[geom]
    radius = float(model.geom_size[geom, 0])
    if int(model.geom_type[geom]) == int(mujoco.mjtGeom.mjGEOM_SPHERE):
        return centre, centre, radius
    half = float(model.geom_size[geom, 1]) * data.geom_xmat[geom].reshape(3, 3)[:, 2]
    return centre - half, centre + half, radius


def closest_points(
    p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The closest points of segments p0-p1 and q0-q1 (either may be a point)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    eps = 1e-12
    if a <= eps and e <= eps:
        return p0.copy(), q0.copy()
    if a <= eps:
        s, t = 0.0, float(np.clip(f / e, 0.0, 1.0))
    else:
        c = float(d1 @ r)
        if e <= eps:
            s, t = float(np.clip(-c / a, 0.0, 1.0)), 0.0
        else:
            b = float(d1 @ d2)
            denom = a * e - b * b
            s = float(np.clip((b * f - c * e) / denom, 0.0, 1.0)) if denom > eps else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                s, t = float(np.clip(-c / a, 0.0, 1.0)), 0.0
            elif t > 1.0:
                s, t = float(np.clip((b - c) / a, 0.0, 1.0)), 1.0
    return p0 + s * d1, q0 + t * d2


def gap(
    model: mujoco.MjModel, data: mujoco.MjData, pair: GeomPair
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """The gap between the pair's surfaces (negative: overlapping), the unit normal from a to b, and the
    closest points on their axes."""
    a0, a1, ra = segment(model, data, pair.a)
    b0, b1, rb = segment(model, data, pair.b)
    pa, pb = closest_points(a0, a1, b0, b1)
    diff = pb - pa
    dist = float(np.linalg.norm(diff))
    normal = diff / dist if dist > 1e-9 else np.array([0.0, 0.0, 1.0])
    return dist - ra - rb, normal, pa, pb


def _names(m: mujoco.MjModel, prefix: str, pairs) -> set[tuple[str, str]]:
    def n(g: int) -> str:
        return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g).removeprefix(prefix)

    return {(n(p.a), n(p.b)) for p in pairs}


def test_closest_points_of_segments_by_hand() -> None:
    # Crossing at right angles 1 m apart; parallel and offset; a point and a segment past its end.
    a, b = closest_points(
        np.array([-1.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.3, -1, 1]), np.array([0.3, 1, 1])
    )
    assert np.allclose(a, [0.3, 0, 0]) and np.allclose(b, [0.3, 0, 1])
    a, b = closest_points(
        np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([2.0, 0.5, 0]), np.array([3.0, 0.5, 0])
    )
    assert np.allclose(a, [1, 0, 0]) and np.allclose(b, [2, 0.5, 0])
    p = np.array([5.0, 1.0, 0.0])
    a, b = closest_points(p, p, np.array([0.0, 0, 0]), np.array([2.0, 0, 0]))
    assert np.allclose(a, p) and np.allclose(b, [2, 0, 0])


def test_limb_pairs_follow_mujocos_collision_filter() -> None:
    world = build_body_world([PlayerConfig()], motors=[True])
    m, p = world.model, world.players[0]
    names = _names(m, p.prefix, limb_pairs(m, p.body_ids, p.prefix))
    assert ("upper_waist", "right_lower_arm") in names and ("head", "right_upper_arm") in names
    # Body and parent never collide in MuJoCo (the shoulder on the torso, the forearm on the upper arm).
    assert ("torso", "right_upper_arm") not in names and ("right_upper_arm", "right_lower_arm") not in names
    assert not any("foot" in a or "foot" in b or "blade" in a or "blade" in b for a, b in names)


def _random_poses(seed: int, n: int):
    """`n` random poses of one body (any hinge angle in its range, overlaps included): (model, player,
    data) after mj_forward at each."""
    world = build_body_world([PlayerConfig()], motors=[True])
    m, p = world.model, world.players[0]
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(READY_KEY).id)
    rng = np.random.default_rng(seed)
    lo, hi = m.jnt_range[m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE].T
    for _ in range(n):
        d.qpos[p.joint_qpos] = rng.uniform(lo, hi)
        mujoco.mj_forward(m, d)
        yield m, p, d


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gaps_are_mujocos_geom_distances(seed: int) -> None:
    m, p, d = next(_random_poses(seed, 1))
    fromto = np.zeros(6)
    for pair in limb_pairs(m, p.body_ids, p.prefix):
        g, normal, _, _ = gap(m, d, pair)
        want = mujoco.mj_geomDistance(m, d, pair.a, pair.b, 10.0, fromto)
        assert g == pytest.approx(want, abs=1e-6)
        assert np.linalg.norm(normal) == pytest.approx(1.0)
        # The QP skips pairs by this bound, so it must never exceed the gap.
        centres = np.linalg.norm(d.geom_xpos[pair.a] - d.geom_xpos[pair.b])
        assert centres - reach(m)[pair.a] - reach(m)[pair.b] <= want + 1e-9


@pytest.mark.parametrize("seed", [3, 4])
def test_the_qps_gaps_from_mujoco_are_the_axes_closest_points_by_hand(seed: int) -> None:
    """The QP takes each near pair's gap from one mj_geomDistance call (`axis_gap`); its gap, normal and
    axis points are those of the segments' closest points computed by hand (`gap`), overlaps included,
    and a pair beyond the activation distance comes back as inf."""
    near = overlapping = far = 0
    for m, p, d in _random_poses(seed, 4):
        for pair in limb_pairs(m, p.body_ids, p.prefix):
            want, normal, pa, pb = gap(m, d, pair)
            got, n, qa, qb = axis_gap(m, d, pair, 0.06, np.zeros(6))
            if want >= 0.06 + 1e-9:
                assert got == np.inf
                far += 1
                continue
            if want > 0.06 - 1e-9:
                continue  # at the cut-off itself either answer is right
            near += 1
            overlapping += want < 0.0
            assert got == pytest.approx(want, abs=1e-6)
            assert (
                np.allclose(n, normal, atol=1e-5)
                and np.allclose(qa, pa, atol=1e-5)
                and np.allclose(qb, pb, atol=1e-5)
            )
    assert near > 10 and overlapping > 0 and far > 10


def _pull_the_paddle_into_the_waist(self_contact: bool) -> tuple[int, float]:
    """0.5 s with the paddle's goal at the waist's centre (weight 100): steps with a MuJoCo contact
    between the paddle arm and the trunk, and the smallest gap between them (MuJoCo's distance)."""
    world = build_body_world([PlayerConfig()], motors=[True])
    m, p = world.model, world.players[0]
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(READY_KEY).id)
    cfg = QPConfig() if self_contact else replace(QPConfig(), self_contact=None)
    body = BodyController(m, p, qp=cfg)
    s = ClipTrack(load_clip(MOTIONS / "ready.npz"), PlayerConfig()).sample(0.0)
    mujoco.mj_forward(m, d)
    trunk = {m.geom(f"{p.prefix}{n}").id for n in ("pelvis", "upper_waist", "torso", "head")}
    arm = {m.geom(f"{p.prefix}{n}").id for n in ("right_upper_arm", "right_lower_arm", "right_hand")}
    goal = T.PaddleGoal(d.geom_xpos[m.geom(f"{p.prefix}upper_waist").id].copy(), s.paddle_rot,
                        np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))  # fmt: skip
    return _press(m, p, d, body, Command(s, paddle=goal, paddle_weight=100.0), 0.5, arm, trunk, 0.85)


def _press(
    m, p, d, body, cmd, seconds: float, arm: set, against: set, standing_z: float
) -> tuple[int, float]:
    """`seconds` of `cmd` on `body`: steps with a MuJoCo contact between a geom of `arm` and one of
    `against`, and the smallest distance between them (MuJoCo's); the body must still stand."""
    touching, smallest, fromto = 0, np.inf, np.zeros(6)
    for _ in range(int(seconds / m.opt.timestep)):
        log = body.step(float(d.time), d, cmd)
        assert not log.status.startswith("no solution")
        pairs = {(c.geom1, c.geom2) for c in d.contact[: d.ncon]}
        touching += any((a in against and b in arm) or (b in against and a in arm) for a, b in pairs)
        smallest = min(
            smallest, *(mujoco.mj_geomDistance(m, d, a, b, 1.0, fromto) for a in against for b in arm)
        )
        mujoco.mj_step(m, d)
    assert d.qpos[p.root_qpos.start + 2] > standing_z  # still standing
    return touching, smallest


def test_the_qp_keeps_the_arm_off_the_waist_where_the_paddle_goal_pulls_it_in() -> None:
    touching, smallest = _pull_the_paddle_into_the_waist(self_contact=False)
    assert touching > 10 and smallest < 0.0  # the goal does drive the forearm into the body
    touching, smallest = _pull_the_paddle_into_the_waist(self_contact=True)
    assert touching == 0 and smallest > 0.0


def test_obstacle_pairs_are_the_bodys_shapes_against_the_table_and_net() -> None:
    world = build_body_world([PlayerConfig()], motors=[True])
    m, p = world.model, world.players[0]
    pairs = obstacle_pairs(m, p.body_ids)
    walls = {m.geom(pr.b).name for pr in pairs}
    shapes = {m.geom(pr.a).name.removeprefix(p.prefix) for pr in pairs}
    assert walls == {"table_solid", "net_solid"}
    assert {"right_hand", "right_lower_arm", "right_thigh", "head", "torso"} <= shapes
    assert not any("foot" in n or "blade" in n for n in shapes)  # boxes and the blade are not rows


def test_box_bound_is_the_distance_to_the_box_by_hand() -> None:
    world = build_body_world([PlayerConfig()], motors=[True])
    m, p = world.model, world.players[0]
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(READY_KEY).id)
    mujoco.mj_forward(m, d)
    table = m.geom("table_solid").id
    head = m.geom(f"{p.prefix}head").id
    # The table top (TableDims): |x| <= 1.37, |y| <= 0.7625, its surface at z = 0.76; the head behind its
    # end and above it: sqrt(dx^2 + dz^2).
    c = d.geom_xpos[head]
    assert abs(c[0]) > 1.37 and abs(c[1]) < 0.7625 and c[2] > 0.76
    want = np.hypot(abs(c[0]) - 1.37, c[2] - 0.76)
    assert box_bound(m, d, np.array([head]), np.array([table]))[0] == pytest.approx(want, abs=1e-9)
    g, away, _ = obstacle_gap(m, d, GeomPair(head, table))
    assert g == pytest.approx(mujoco.mj_geomDistance(m, d, head, table, 1.0, np.zeros(6)))
    assert g >= want - reach(m)[head] - 1e-9 and abs(np.linalg.norm(away) - 1.0) < 1e-9


def _pull_the_hand_into_the_table(clear: bool) -> tuple[int, float]:
    """0.6 s with the paddle's goal 3 cm inside the table top, 0.2 m beyond its end (weight 100), the
    blade's own collisions off (the rows are for the body's shapes): steps with a MuJoCo contact between
    the arm and the table, and the smallest distance between them."""
    world = build_body_world([PlayerConfig()], motors=[True])
    m, p = world.model, world.players[0]
    m.geom_contype[m.geom(f"{p.prefix}blade").id] = 0
    m.geom_conaffinity[m.geom(f"{p.prefix}blade").id] = 0
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(READY_KEY).id)
    sc = SelfContactConfig(obstacles=clear)
    body = BodyController(m, p, qp=replace(QPConfig(), self_contact=sc))
    s = ClipTrack(load_clip(MOTIONS / "ready.npz"), PlayerConfig()).sample(0.0)
    mujoco.mj_forward(m, d)
    table = m.geom("table_solid").id
    arm = {m.geom(f"{p.prefix}{n}").id for n in ("right_upper_arm", "right_lower_arm", "right_hand")}
    hand = d.site_xpos[p.paddle_site_id]
    goal = T.PaddleGoal(np.array([-1.37 + 0.2, hand[1], 0.76 - 0.03]), s.paddle_rot,
                        np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))  # fmt: skip
    return _press(m, p, d, body, Command(s, paddle=goal, paddle_weight=100.0), 0.6, arm, {table}, 0.8)


def test_the_qp_keeps_the_arm_off_the_table_where_the_paddle_goal_is_inside_it() -> None:
    touching, smallest = _pull_the_hand_into_the_table(clear=False)
    assert touching > 10 and smallest < 0.0  # the goal does press the hand into the table
    touching, smallest = _pull_the_hand_into_the_table(clear=True)
    assert touching == 0 and smallest > 0.0
