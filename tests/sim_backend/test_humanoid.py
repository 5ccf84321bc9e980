"""The humanoid's contract (names, gains, mirroring, height) and the body world's ready stance."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim_backend.world.body_world import READY_KEY, BodyWorld, build_body_world
from sim_backend.world.humanoid import BODY_NAMES, PlayerConfig, joint_names, mirror_action_map, ready_pose

# The contract, written out independently of the code under test.
EXPECTED_BODIES = (
    "pelvis",
    "torso",
    "head",
    "right_upper_arm",
    "right_lower_arm",
    "right_hand",
    "left_upper_arm",
    "left_lower_arm",
    "left_hand",
    "right_thigh",
    "right_shin",
    "right_foot",
    "left_thigh",
    "left_shin",
    "left_foot",
)
# FACTS.md, PD gains kp/kd (ASE).
FACTS_GAINS = {
    "abdomen": (1000, 100),
    "neck": (100, 10),
    "shoulder": (400, 40),
    "elbow": (300, 30),
    "wrist": (100, 10),
    "hip": (500, 50),
    "knee": (500, 50),
    "ankle": (400, 40),
}
TABLE_SURFACE_Z_M = 0.76
RIGHT, LEFT = PlayerConfig("right"), PlayerConfig("left")


def _group(joint: str) -> str:
    stem = joint.removeprefix("right_").removeprefix("left_")
    return stem.rsplit("_", 1)[0] if stem[-2:] in ("_x", "_y", "_z") else stem


def _ready_data(world: BodyWorld) -> mujoco.MjData:
    data = mujoco.MjData(world.model)
    mujoco.mj_resetDataKeyframe(world.model, data, world.model.key(READY_KEY).id)
    mujoco.mj_forward(world.model, data)
    return data


@pytest.fixture(scope="module")
def worlds() -> dict[str, BodyWorld]:
    return {
        "right": build_body_world([RIGHT]),
        "left": build_body_world([LEFT]),
        "right_left": build_body_world([RIGHT, LEFT]),
        "left_right": build_body_world([LEFT, RIGHT]),
    }


def test_body_names_are_the_contract(worlds):
    assert BODY_NAMES == EXPECTED_BODIES
    for key in ("right_left", "left_right"):
        model = worlds[key].model
        names = {model.body(i).name for i in range(model.nbody)}
        assert names == {"world"} | {f"p{i}_{n}" for i in (0, 1) for n in EXPECTED_BODIES}
        for i, player in enumerate(worlds[key].players):
            assert [model.body(b).name for b in player.body_ids] == [f"p{i}_{n}" for n in EXPECTED_BODIES]


def test_31_actuated_hinges_with_wrists_on_the_playing_hand(worlds):
    for hand, other in (("right", "left"), ("left", "right")):
        world = worlds[hand]
        names = joint_names(PlayerConfig(hand))
        assert len(names) == 31 and world.model.nu == 31
        assert {f"{hand}_wrist_x", f"{hand}_wrist_y", f"{hand}_wrist_z"} <= set(names)
        assert not any(n.startswith(f"{other}_wrist") for n in names)
        player = world.players[0]
        assert [world.model.actuator(a).name for a in player.actuator_ids] == [f"p0_{n}" for n in names]
        assert world.model.joint("p0_root").type == mujoco.mjtJoint.mjJNT_FREE
    assert worlds["right_left"].model.nu == 62


def test_gains_match_facts_and_ctrl_ranges_are_joint_ranges(worlds):
    model = worlds["right_left"].model
    for a in range(model.nu):
        name = model.actuator(a).name[3:]
        kp, kv = FACTS_GAINS[_group(name)]
        assert model.actuator_gainprm[a, 0] == pytest.approx(kp)
        assert model.actuator_biasprm[a, 1:3] == pytest.approx([-kp, -kv])
        joint = model.actuator_trnid[a, 0]
        assert model.actuator_ctrlrange[a] == pytest.approx(model.jnt_range[joint])
        assert model.actuator_ctrllimited[a] and model.actuator_forcelimited[a]


def test_mass_and_default_height(worlds):
    model = worlds["right"].model
    assert 55.0 <= model.body_subtreemass[worlds["right"].players[0].body_ids[0]] <= 70.0
    assert _standing_height_m(RIGHT) == pytest.approx(1.75, rel=0.01)


def _standing_height_m(config: PlayerConfig) -> float:
    """Head top above the soles with every hinge at zero."""
    world = build_body_world([config])
    data = mujoco.MjData(world.model)
    mujoco.mj_kinematics(world.model, data)
    head = world.model.geom("p0_head").id
    feet = world.players[0].foot_geom_ids
    sole = min(data.geom_xpos[g, 2] - world.model.geom_size[g, 2] for g in feet)
    return float(data.geom_xpos[head, 2] + world.model.geom_size[head, 0] - sole)


def test_height_scales_the_body_uniformly():
    tall = PlayerConfig(height_m=1.90)
    assert _standing_height_m(tall) / _standing_height_m(RIGHT) == pytest.approx(1.90 / 1.75, rel=0.01)


@pytest.mark.parametrize(
    "kwargs",
    [{"height_m": 1.3}, {"height_m": 2.2}, {"height_m": math.nan}, {"height_m": "tall"}, {"height_m": True}],
)
def test_bad_height_is_refused(kwargs):
    with pytest.raises(ValueError, match="height_m"):
        PlayerConfig(**kwargs)


@pytest.mark.parametrize("handedness", ["ambi", "Right", 1])
def test_bad_handedness_is_refused(handedness):
    with pytest.raises(ValueError, match="handedness"):
        PlayerConfig(handedness=handedness)


def _mirror(name: str) -> str:
    for a, b in (("right_", "left_"), ("left_", "right_")):
        if name.startswith(a):
            return b + name[len(a) :]
    return name


def test_left_hander_is_the_mirror_image_of_the_right_hander(worlds):
    r, left = worlds["right"], worlds["left"]
    dr, dl = _ready_data(r), _ready_data(left)
    pr, pl = dr.site_xpos[r.players[0].paddle_site_id], dl.site_xpos[left.players[0].paddle_site_id]
    # Player 0 faces +x, so its right is -y: a right-hander holds the paddle at y < 0.
    assert pr[1] < -0.02 and pl[1] > 0.02
    assert pl == pytest.approx(pr * [1, -1, 1], abs=1e-9)
    flip = np.array([1.0, -1.0, 1.0])
    for name in EXPECTED_BODIES:
        mirrored = _mirror(name)
        assert dl.xpos[left.model.body(f"p0_{name}").id] == pytest.approx(
            flip * dr.xpos[r.model.body(f"p0_{mirrored}").id], abs=1e-9
        )
    # The forehand face (paddle +z) points toward the body's midline from the playing side, mirrored.
    nr = dr.site_xmat[r.players[0].paddle_site_id].reshape(3, 3)[:, 2]
    nl = dl.site_xmat[left.players[0].paddle_site_id].reshape(3, 3)[:, 2]
    assert nl == pytest.approx(flip * nr, abs=1e-9)


def test_mirror_map_turns_a_right_handers_pose_into_the_left_handers():
    perm, sign = mirror_action_map(LEFT)
    assert sorted(perm) == list(range(31)) and set(np.abs(sign)) == {1.0}
    assert sign * ready_pose(RIGHT)[perm] == pytest.approx(ready_pose(LEFT), abs=1e-12)
    names_l, names_r = joint_names(LEFT), joint_names(RIGHT)
    expected_sign = {"left_wrist_x": -1, "left_wrist_y": 1, "left_elbow": 1, "abdomen_z": -1, "right_knee": 1}
    for name, s in expected_sign.items():
        i = names_l.index(name)
        assert names_r[perm[i]] == _mirror(name) and sign[i] == s
    back_perm, back_sign = mirror_action_map(RIGHT)
    a = np.random.default_rng(0).normal(size=31)
    assert back_sign * (sign * a[perm])[back_perm] == pytest.approx(a)


def test_ready_pose_is_a_table_tennis_stance(worlds):
    for hand in ("right", "left"):
        world = worlds[hand]
        model, data = world.model, _ready_data(world)
        player = world.players[0]
        pose = ready_pose(PlayerConfig(hand))
        ranges = model.jnt_range[model.actuator_trnid[player.actuator_ids, 0]]
        assert np.all(pose >= ranges[:, 0]) and np.all(pose <= ranges[:, 1])
        assert data.ctrl[player.actuator_ids] == pytest.approx(pose)
        angle = dict(zip(joint_names(PlayerConfig(hand)), np.degrees(pose), strict=True))
        assert 25 <= angle["right_knee"] <= 35 and 25 <= angle["left_knee"] <= 35
        assert -100 <= angle[f"{hand}_elbow"] <= -80
        pelvis = data.xpos[player.body_ids[0]]
        paddle = data.site_xpos[player.paddle_site_id]
        assert paddle[2] == pytest.approx(TABLE_SURFACE_Z_M + 0.2, abs=0.1)
        assert 0.15 <= paddle[0] - pelvis[0] <= 0.6  # in front of a player facing +x
        torso_up = data.xmat[player.body_ids[1]].reshape(3, 3)[:, 2]
        assert 0.1 <= torso_up[0] <= 0.6  # leaning forward
        for foot, geom in zip(player.body_ids[[11, 14]], player.foot_geom_ids, strict=True):
            assert data.xmat[foot].reshape(3, 3)[:, 2] == pytest.approx([0, 0, 1], abs=1e-9)
            corners_z = data.geom_xpos[geom, 2] - model.geom_size[geom, 2]
            assert 0.0 < corners_z < 0.002


@pytest.mark.parametrize("key", ["right_left", "left_right"])
def test_both_players_stand_in_the_ready_pose_for_10_s(worlds, key):
    world = worlds[key]
    model = world.model
    data = _ready_data(world)
    assert world.players[0].config.handedness != world.players[1].config.handedness
    pelvis = [p.body_ids[0] for p in world.players]
    feet = np.concatenate([p.body_ids[[11, 14]] for p in world.players])
    start_z, start_feet = data.xpos[pelvis, 2].copy(), data.xpos[feet, :2].copy()
    assert start_z[0] == pytest.approx(start_z[1])
    low_z = start_z.copy()
    for _ in range(round(10.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        low_z = np.minimum(low_z, data.xpos[pelvis, 2])
    assert np.all(np.isfinite(data.qpos))
    assert np.all(low_z > 0.8 * start_z)
    assert np.linalg.norm(data.xpos[feet, :2] - start_feet, axis=1).max() < 0.02
    # Each still faces its opponent across the table.
    for p, x_sign in zip(world.players, (1.0, -1.0), strict=True):
        assert x_sign * data.xmat[p.body_ids[0]].reshape(3, 3)[0, 0] > 0.9


def test_players_stand_on_their_own_sides(worlds):
    world = worlds["right_left"]
    data = _ready_data(world)
    x0, x1 = (data.xpos[p.body_ids[0], 0] for p in world.players)
    assert x0 == pytest.approx(-(2.74 / 2 + 0.45)) and x1 == pytest.approx(2.74 / 2 + 0.45)
    p0 = world.players[0]
    assert data.qpos[p0.root_qpos].shape == (7,) and data.qpos[p0.joint_qpos].shape == (31,)
    assert data.qvel[p0.root_qvel].shape == (6,) and data.qvel[p0.joint_qvel].shape == (31,)
    assert world.model.site(p0.paddle_site_id).name == "p0_paddle"
    names = [world.model.geom(g).name for g in range(world.model.ngeom)]
    m = world.model

    def collide(a: int, b: int) -> bool:  # MuJoCo's rule for geoms of different bodies
        return bool(m.geom_contype[a] & m.geom_conaffinity[b] or m.geom_contype[b] & m.geom_conaffinity[a])

    paddle_geoms = [g for g, name in enumerate(names) if name.endswith(("blade", "handle"))]
    body_geoms = [
        g for g in range(m.ngeom) if m.geom_bodyid[g] != 0 and g not in paddle_geoms and m.geom_contype[g]
    ]
    fixed = {names[g]: g for g in range(m.ngeom) if m.geom_bodyid[g] == 0}
    # The paddle never touches a body or the floor; the blade meets the solid table and net.
    assert paddle_geoms and not any(
        collide(g, b) for g in paddle_geoms for b in [*body_geoms, fixed["floor"]]
    )
    blades = [g for g in paddle_geoms if names[g].endswith("blade")]
    assert all(collide(g, fixed[n]) for g in blades for n in ("table_solid", "net_solid"))
    assert all(collide(b, fixed["table_solid"]) for b in body_geoms)


def test_gains_scale_with_height_so_other_sizes_stand_too():
    for height in (1.5, 2.0):
        world = build_body_world([PlayerConfig(height_m=height)])
        model, player = world.model, world.players[0]
        knee = player.actuator_ids[joint_names(RIGHT).index("right_knee")]
        f = height / 1.75
        assert model.actuator_gainprm[knee, 0] == pytest.approx(500 * f**4)
        assert model.actuator_biasprm[knee, 2] == pytest.approx(-50 * f**4.5)
        data = _ready_data(world)
        start = data.xpos[player.body_ids[0], 2]
        for _ in range(round(5.0 / model.opt.timestep)):
            mujoco.mj_step(model, data)
        assert data.xpos[player.body_ids[0], 2] > 0.9 * start
