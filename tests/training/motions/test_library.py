"""The shipped library meets the issue's quality bars, measured here from the stored arrays.

Every number is recomputed in this file (finite differences, the documented joint-limit table, a
1-nearest-neighbour classifier written here), not read from the library's own quality module.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from tests.training.motions.conftest import LIBRARY

SKILLS = ("forehand_drive", "forehand_push", "forehand_smash", "backhand_drive", "backhand_push")
FOOTWORK = (
    "ready",
    "split_step",
    "shuffle_left",
    "shuffle_right",
    "crossover_left",
    "crossover_right",
    "recovery",
)
# The issue: pushes 2-5 m/s at contact, drives 6-12 m/s, the smash at least 12 m/s.
SPEED_RANGE_MPS = {
    "forehand_push": (2.0, 5.0),
    "backhand_push": (2.0, 5.0),
    "forehand_drive": (6.0, 12.0),
    "backhand_drive": (6.0, 12.0),
    "forehand_smash": (12.0, math.inf),
}
# docs/bodies.md, the right-hander's limits in degrees, in joint order; the left limbs mirror the right
# ones (x and z limits negated and swapped, y kept) and the wrists exist on the right hand only.
RIGHT_ARM = [(-180, 45), (-180, 60), (-90, 90), (-160, 0), (-70, 80), (-25, 35), (-90, 90)]
LEFT_ARM = [(-45, 180), (-180, 60), (-90, 90), (-160, 0)]
RIGHT_LEG = [(-60, 15), (-140, 60), (-60, 35), (0, 160), (-30, 30), (-55, 55), (-40, 40)]
LEFT_LEG = [(-15, 60), (-140, 60), (-35, 60), (0, 160), (-30, 30), (-55, 55), (-40, 40)]
LIMITS_DEG = np.array(
    [
        (-60, 60),
        (-60, 90),
        (-50, 50),
        (-50, 50),
        (-40, 60),
        (-45, 45),
        *RIGHT_ARM,
        *LEFT_ARM,
        *RIGHT_LEG,
        *LEFT_LEG,
    ]
)
FEET = (11, 14)  # right_foot, left_foot in the body-name contract


def _strokes(library):
    return {n: c for n, c in library.items() if c.skill in SKILLS}


def test_library_holds_five_skills_of_20_plus_variations_and_the_footwork(manifest, library):
    counts = {s: sum(c.skill == s for c in library.values()) for s in (*SKILLS, *FOOTWORK)}
    assert all(counts[s] >= 20 for s in SKILLS), counts
    assert all(counts[f] == 1 for f in FOOTWORK), counts
    for entry in manifest["clips"]:
        assert hashlib.sha256((LIBRARY / entry["file"]).read_bytes()).hexdigest() == entry["sha256"]
    assert min(c.fps for c in library.values()) >= 60


def test_joints_within_the_documented_limits(library):
    lo, hi = np.radians(LIMITS_DEG).T
    for name, clip in library.items():
        q = clip.qpos[:, 7:]
        assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9), name


def test_planted_feet_slide_at_most_1_cm(library):
    for name, clip in library.items():
        for side, body in enumerate(FEET):
            planted = clip.foot_contact[:, side]
            # Split the clip into planted runs and measure each foot's drift from where it landed.
            edges = np.flatnonzero(np.diff(np.r_[0, planted.astype(int), 0]))
            for start, stop in zip(edges[::2], edges[1::2], strict=True):
                xy = clip.body_pos[start:stop, body, :2]
                assert np.linalg.norm(xy - xy[0], axis=1).max() <= 0.01, (name, side, start)
        if clip.skill in SKILLS:
            assert clip.foot_contact.all(), f"{name}: strokes keep both feet planted"


def test_paddle_speed_at_contact_inside_each_skills_range(library):
    for name, clip in _strokes(library).items():
        f = clip.contact_frame
        speed = np.linalg.norm(clip.paddle_pos[f + 1] - clip.paddle_pos[f - 1]) * clip.fps / 2
        lo, hi = SPEED_RANGE_MPS[clip.skill]
        assert lo <= speed <= hi, (name, speed)


def test_no_pops(library):
    for name, clip in library.items():
        vel = np.diff(clip.qpos[:, 7:], axis=0) * clip.fps
        acc = np.diff(vel, axis=0) * clip.fps
        # Faster than an elite throw (~50 rad/s), or a velocity change of 25 rad/s in one 120 Hz frame.
        assert np.abs(vel).max() <= 50.0, name
        assert np.abs(acc).max() <= 3000.0, name


def _heading_features(clip):
    """Paddle position from the pelvis, face normal and velocity at contact, in the pelvis' heading frame."""
    f = clip.contact_frame
    w, x, y, z = clip.qpos[f, 3:7]
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    r = np.array([[math.cos(yaw), math.sin(yaw), 0], [-math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    w, x, y, z = clip.paddle_quat[f]
    normal = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
    vel = (clip.paddle_pos[f + 1] - clip.paddle_pos[f - 1]) * clip.fps / 2
    return np.concatenate([r @ (clip.paddle_pos[f] - clip.qpos[f, :3]), r @ normal, r @ vel])


def test_skills_are_separable_on_held_out_variations(library):
    strokes = _strokes(library)
    held_out = [n for n in strokes if int(n[-2:]) % 4 == 3]
    train = [n for n in strokes if n not in held_out]
    x = np.stack([_heading_features(strokes[n]) for n in train])
    mean, std = x.mean(0), x.std(0)
    z = (x - mean) / std
    correct = 0
    for n in held_out:
        d = np.linalg.norm(z - (_heading_features(strokes[n]) - mean) / std, axis=1)
        correct += strokes[train[int(d.argmin())]].skill == strokes[n].skill
    assert correct / len(held_out) >= 0.95


def test_strokes_differ_the_way_they_do_in_play(library):
    strokes = _strokes(library)
    lateral = {s: [] for s in SKILLS}
    height = {s: [] for s in SKILLS}
    for clip in strokes.values():
        f = _heading_features(clip)
        lateral[clip.skill].append(f[1])
        height[clip.skill].append(clip.paddle_pos[clip.contact_frame, 2])
    # Backhands in front of the body; forehands out on the right (the player's -y).
    assert max(abs(y) for s in ("backhand_drive", "backhand_push") for y in lateral[s]) < 0.2
    assert max(y for s in ("forehand_drive", "forehand_smash") for y in lateral[s]) < -0.25
    # The smash is played high, above every other stroke; pushes over the table, low.
    assert min(height["forehand_smash"]) > max(h for s in SKILLS[:2] + SKILLS[3:] for h in height[s])
    assert max(h for s in ("forehand_push", "backhand_push") for h in height[s]) < 1.0
    # Open face on pushes: the hitting face points upward at contact.
    for clip in strokes.values():
        face = _heading_features(clip)[3:6] * (1 if clip.skill.startswith("forehand") else -1)
        if clip.skill.endswith("push"):
            assert face[2] > 0.5, clip.meta["name"]


def test_kinetic_chain_and_knee_flexion_in_drives(library):
    for clip in _strokes(library).values():
        if clip.skill == "forehand_push" or clip.skill == "backhand_push":
            continue
        cf = clip.contact_frame
        w, x, y, z = clip.qpos[:, 3:7].T
        pelvis_yaw = np.unwrap(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
        window = slice(cf - 30, cf + 1)
        yaw_rate = np.abs(np.gradient(pelvis_yaw, 1 / clip.fps))[window]
        trunk_rate = np.abs(np.gradient(clip.qpos[:, 7 + 2], 1 / clip.fps))[window]  # abdomen_z
        paddle_speed = np.linalg.norm(np.gradient(clip.paddle_pos, 1 / clip.fps, axis=0), axis=1)[window]
        # Hips turn fastest before the trunk does, and the trunk before the paddle.
        assert yaw_rate.argmax() < trunk_rate.argmax() < paddle_speed.argmax(), clip.meta["name"]
        # The knees load during the backswing: the pelvis is lower than at the start.
        assert clip.qpos[:cf, 2].min() < clip.qpos[0, 2] - 0.02, clip.meta["name"]


@pytest.mark.parametrize("skill", SKILLS)
def test_variations_cover_heights_sides_and_timings(library, skill):
    clips = [c for c in library.values() if c.skill == skill]
    contact = np.stack([c.paddle_pos[c.contact_frame] for c in clips])
    times = np.array([c.contact_frame / c.fps for c in clips])
    assert np.ptp(contact[:, 2]) >= 0.09  # contact heights
    assert np.ptp(contact[:, 1]) >= 0.12  # left / right of the body
    assert np.ptp(contact[:, 0]) >= 0.10  # near / far
    assert np.ptp(times) >= 0.08  # timings


def test_no_self_penetration(library):
    """MuJoCo's own collision detector on the body world, with the paddle's blade made solid."""
    import mujoco

    from sim_backend.world.body_world import build_body_world
    from sim_backend.world.humanoid import PlayerConfig

    model = build_body_world([PlayerConfig()]).model
    blade = model.geom("p0_blade").id
    model.geom_contype[blade] = model.geom_conaffinity[blade] = 1
    floor = model.geom("floor").id
    data = mujoco.MjData(model)
    for name, clip in library.items():
        for f in range(0, clip.n_frames, 3):
            data.qpos[:] = clip.qpos[f]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_collision(model, data)
            # The body against itself: the floor and the solid table are the world's (geoms of body 0);
            # where the push clips reach into the table edge is measured in docs/wbc.md.
            depth = [
                -c.dist
                for c in data.contact[: data.ncon]
                if floor not in (c.geom1, c.geom2)
                and model.geom_bodyid[c.geom1]
                and model.geom_bodyid[c.geom2]
            ]
            # Capsules stand in for flesh: a graze under 1 cm is not a penetration.
            assert max(depth, default=0.0) <= 0.01, (name, f)
