"""References for the tracking policy: placed and blended clips, the control law, the stroke library, bad input."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from sim_backend.skill.ball_control import choose_skill
from sim_backend.skill.bundle import BundleError
from sim_backend.skill.loaders import load_controller
from sim_backend.skill.motion_clip import MotionClip
from sim_backend.skill.reference import DEFAULT_MOTIONS, Placement, Reference, Stroke, StrokeLibrary
from sim_backend.skill.tracking import TrackingLaw
from sim_backend.world.humanoid import (
    PD_GAINS,
    REFERENCE_HEIGHT_M,
    PlayerConfig,
    joint_names,
    joint_ranges_rad,
)
from sim_backend.world.physics import BallPhysics


def _stroke(root_xy=(1.0, 0.0), contact=(1.4, -0.5, 0.95), frames=4, fps=60.0) -> Stroke:
    qpos = np.zeros((frames, 38))
    qpos[:, 0:2] = root_xy
    qpos[:, 2] = 0.9
    qpos[:, 3] = 1.0  # identity orientation: facing +x
    qpos[:, 0] += np.arange(frames) * 0.01  # walking forward 0.6 m/s
    qvel = np.zeros((frames, 37))
    qvel[:, 0] = 0.6
    clip = MotionClip(fps, qpos, np.zeros((frames, 15, 3)), np.zeros((frames, 3)), np.tile([1.0, 0, 0, 0], (frames, 1)),
                      np.zeros((frames, 3)), np.ones((frames, 2), bool), "forehand_drive", 1)  # fmt: skip
    return Stroke(clip, qvel, 1 / fps, np.array(contact), np.array([1.0, 0, 0]), np.array([5.0, 1.0, 0.0]))


def _yaw(q):
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def test_a_placement_rotates_about_z_then_shifts():
    stroke = _stroke()
    place = Placement(stroke, t0_s=0.0, yaw=math.pi / 2, shift=np.array([0.5, 0.2, 0.0]))
    q, v, phase = place.sample(0.0)
    # Root (1, 0) rotated a quarter turn is (0, 1); shifted: (0.5, 1.2). Height untouched.
    assert np.allclose(q[0:3], [0.5, 1.2, 0.9])
    assert math.isclose(_yaw(q[3:7]), math.pi / 2, abs_tol=1e-12)
    # Forward velocity +x becomes +y.
    assert np.allclose(v[0:3], [0.0, 0.6, 0.0])
    assert phase == 0.0
    # Half-way between frames 1 and 2 (t = 1.5 / 60 s): linear interpolation of the root.
    q, _, phase = place.sample(1.5 / 60)
    assert np.allclose(q[0:2], [0.5 - 0.0, 1.2 + 0.015])
    assert math.isclose(phase, 1.5 / 3)
    # After the clip's end the last frame is held.
    q_end, _, phase = place.sample(10.0)
    assert np.allclose(q_end[0:2], [0.5, 1.2 + 0.03]) and phase == 1.0


def test_at_contact_puts_the_paddle_on_the_ball_and_keeps_the_clip_height():
    stroke = _stroke()
    ball = np.array([-1.1, 0.3, 1.05])
    for yaw in (0.0, 0.3, math.pi):
        place = Placement.at_contact(stroke, 2.0, ball, yaw)
        p = place.world_point(stroke.contact_pos)
        assert np.allclose(p[0:2], ball[0:2]) and math.isclose(p[2], 0.95)
        assert math.isclose(place.t0_s, 2.0 - stroke.contact_s)


def test_reference_blends_from_the_held_pose_over_a_distance_dependent_time():
    a = Placement(_stroke(), 0.0, 0.0, np.zeros(3))
    b = Placement(_stroke(), 1.0, 0.0, np.array([0.0, 0.8, 0.0]))
    ref = Reference(a, min_blend_s=0.25, move_speed_mps=1.0)
    held, _, _ = a.sample(1.0)
    ref.play(b)
    # From a's held last frame (x 1.03, y 0) to b's first (x 1.0, y 0.8) at 1 m/s.
    assert math.isclose(ref.blend_s, math.hypot(0.03, 0.8))
    q0, _, _ = ref.sample(1.0)
    assert np.allclose(q0, held)
    q_mid, _, _ = ref.sample(1.0 + ref.blend_s / 2)  # smoothstep(0.5) = 0.5: half-way across
    assert math.isclose(q_mid[1], 0.4, abs_tol=1e-9)
    q1, _, _ = ref.sample(1.81)
    assert np.allclose(q1, b.sample(1.81)[0])
    # A replan before the blend begins drops the pending segment.
    c = Placement(_stroke(), 3.0, 0.0, np.zeros(3))
    ref.play(c)
    ref.cancel_pending(2.0)
    assert ref.current is b


def test_the_tracking_law_leads_by_kv_over_kp_and_clips_to_the_joint_range():
    config = PlayerConfig()
    law = TrackingLaw(config, action_scale_rad=0.5)
    names = joint_names(config)
    shoulder = names.index("right_shoulder_y")
    f = config.height_m / REFERENCE_HEIGHT_M
    g = PD_GAINS["shoulder"]
    # kp scales with f^4 and kv with f^4.5 (humanoid.PdGains.scaled): the lead is kv/kp * sqrt(f).
    assert math.isclose(
        law.lead_s[shoulder], g.kv_nms_per_rad / g.kp_nm_per_rad * math.sqrt(f), rel_tol=1e-12
    )
    ranges = joint_ranges_rad(config)
    ref = ranges.mean(axis=1)
    vel = np.zeros(31)
    vel[shoulder] = 2.0
    action = np.zeros(31)
    action[0] = 0.4
    ctrl = law.ctrl(ref, vel, action)
    assert math.isclose(ctrl[shoulder], ref[shoulder] + 0.1 * math.sqrt(f) * 2.0)
    assert math.isclose(ctrl[0], ref[0] + 0.2)
    far = law.ctrl(ranges[:, 1], np.full(31, 100.0), np.ones(31))
    assert np.allclose(far, ranges[:, 1])
    off = TrackingLaw(config, 0.5, velocity_feedforward=False)
    assert np.all(off.lead_s == 0.0)


@pytest.mark.parametrize(
    "rel, skill",
    [
        ((0.35, -0.5, 1.0), "forehand_drive"),
        ((0.35, 0.05, 1.0), "backhand_drive"),
        ((0.75, -0.4, 0.9), "forehand_push"),
        ((0.75, 0.0, 0.9), "backhand_push"),
        ((0.35, -0.5, 1.4), "forehand_smash"),
    ],
)
def test_skill_choice_follows_the_rule_table_for_a_right_hander(rel, skill):
    assert choose_skill(np.array(rel), 1.0) == skill
    # A left-hander's forehand is on the other side.
    mirrored = np.array([rel[0], -rel[1], rel[2]])
    assert choose_skill(mirrored, -1.0) == skill


def test_the_stroke_library_loads_every_skill_and_names_what_is_wrong(tmp_path):
    lib = StrokeLibrary.load()
    assert {s: len(v) for s, v in lib.strokes.items()} == {s: 24 for s in lib.strokes}
    assert lib.ready.clip.skill == "ready"
    with pytest.raises(BundleError, match="manifest"):
        StrokeLibrary.load(tmp_path)
    # A library without backhand pushes.
    copy = tmp_path / "lib"
    shutil.copytree(DEFAULT_MOTIONS, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["clips"] = [c for c in manifest["clips"] if not c["name"].startswith("backhand_push")]
    (copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(BundleError, match="backhand_push"):
        StrokeLibrary.load(copy)


def test_controller_bundles_are_checked(tmp_path):
    with pytest.raises(BundleError, match="no controller bundle"):
        load_controller(tmp_path / "missing.npz")
    bad = tmp_path / "corrupt.npz"
    bad.write_bytes(b"not a bundle")
    with pytest.raises(BundleError):
        load_controller(bad)


def test_the_shipped_tracker_loads_and_matches_the_player_observation():
    from sim_backend.skill.controller import SkillController
    from sim_backend.world.body_world import build_body_world

    policy = load_controller(None)
    assert policy.kind == "imitation"
    world = build_body_world([PlayerConfig()])
    lib = StrokeLibrary.load()
    SkillController(policy, lib, BallPhysics(), 0, world.players[0], 0.0)  # checks the observation spec
    assert Path(policy.manifest["provenance"]["commit"])  # provenance is recorded


def test_a_bundle_with_another_observation_is_refused_by_name(tmp_path):
    from sim_backend.skill.bundle import Segment, Spec, save_bundle
    from sim_backend.skill.controller import SkillController
    from sim_backend.world.body_world import build_body_world

    obs = Spec((Segment("body", 20),))
    manifest = {
        "name": "wrong", "kind": "imitation", "skill": None, "control_hz": 30.0,
        "obs_spec": obs.to_json(), "action_spec": Spec((Segment("pd_target_offsets", 31),)).to_json(),
        "activation": "relu", "output": "identity",
    }  # fmt: skip
    rng = np.random.default_rng(0)
    path = save_bundle(tmp_path / "wrong.npz", manifest, np.zeros(20), np.ones(20), 5.0,
                       [rng.normal(size=(8, 20)), rng.normal(size=(31, 8))], [np.zeros(8), np.zeros(31)])  # fmt: skip
    policy = load_controller(path)
    world = build_body_world([PlayerConfig()])
    with pytest.raises(BundleError, match="expects observations"):
        SkillController(policy, StrokeLibrary.load(), BallPhysics(), 0, world.players[0], 0.0)


@pytest.mark.parametrize("config", [PlayerConfig("left"), PlayerConfig("right", 1.9)])
def test_other_players_get_mirrored_or_scaled_strokes_whose_kinematics_agree(config):
    from sim_backend.skill.reference import ReferenceKinematics

    right = StrokeLibrary.load()
    lib = StrokeLibrary.load(config=config)
    fk = ReferenceKinematics(config)
    f = config.height_m / REFERENCE_HEIGHT_M
    for skill in ("forehand_drive", "backhand_push"):
        for a, b in zip(right.strokes[skill][:4], lib.strokes[skill][:4], strict=True):
            frame = b.clip.contact_frame
            # The adapted clip's own forward kinematics puts the paddle where its contact point says
            # (exactly for a mirror; within 1.5 cm for another height: the paddle itself is not scaled).
            _, paddle = fk(b.clip.qpos[frame], [])
            assert np.linalg.norm(paddle - b.contact_pos) < (1e-6 if f == 1 else 0.015)
            if config.handedness == "left":
                assert np.allclose(b.contact_pos, a.contact_pos * [1, -1, 1])
                assert np.allclose(b.contact_vel, a.contact_vel * [1, -1, 1])
            else:
                x0 = a.clip.qpos[0, 0]
                assert np.allclose(
                    b.contact_pos,
                    [x0 + f * (a.contact_pos[0] - x0), f * a.contact_pos[1], f * a.contact_pos[2]],
                )


def test_a_left_hander_sees_exactly_what_the_right_hander_would_in_the_mirror():
    import mujoco

    from sim_backend.players.humanoid import BodyGroup
    from sim_backend.skill.controller import SkillController

    policy = load_controller(None)
    obs = {}
    for hand in ("right", "left"):
        config = PlayerConfig(hand)
        lib = StrokeLibrary.load(config=config)
        group = BodyGroup([config], [0])
        ctl = SkillController(policy, lib, BallPhysics(), 0, group.world.players[0], 0.0)
        stroke = lib.strokes["forehand_drive"][5]
        ctl.reference = Reference(Placement(stroke, 0.0, 0.0, np.zeros(3)))
        # The body a few frames before the reference, moving as the clip does.
        p = group.world.players[0]
        group.data.qpos[p.root_qpos.start : p.joint_qpos.stop] = stroke.clip.qpos[50]
        group.data.qvel[p.root_qvel.start : p.joint_qvel.stop] = stroke.qvel[50]
        mujoco.mj_forward(group.model, group.data)
        obs[hand], _, _ = ctl.observe(50 / stroke.clip.fps, group.data, group.paddle(0))
    np.testing.assert_allclose(obs["left"], obs["right"], atol=1e-5)
