"""The ball-control residual: its one-step reward (Eq. 5-7 in one-step form) against hand computation."""

from __future__ import annotations

import math

import numpy as np

from training.ball_control.config import BallControlConfig, ball_reward
from training.drill import StrokeRecord


def test_the_reward_adds_paddle_landing_and_upright_terms():
    cfg = BallControlConfig()  # weights 0.8 / 0.8 / 0.2, sigmas 0.1 m (paddle) and 0.3 m (landing)
    good = StrokeRecord("forehand_drive", (1.0, 0.0), True, hit=True, good=True, landing_xy=(1.3, 0.0))
    assert math.isclose(ball_reward(good, cfg), 0.8 + 0.8 * math.exp(-0.5) + 0.2)
    missed = StrokeRecord("forehand_drive", (1.0, 0.0), True, closest_m=0.1)
    assert math.isclose(ball_reward(missed, cfg), 0.8 * math.exp(-0.5) + 0.2)
    # Touched but not returned: the full paddle term, no landing term.
    touched = StrokeRecord("forehand_drive", (1.0, 0.0), True, hit=True, landing_xy=(-0.5, 0.0))
    assert math.isclose(ball_reward(touched, cfg), 1.0)
    fell = StrokeRecord("forehand_drive", (1.0, 0.0), True, closest_m=math.inf, fell=True)
    assert ball_reward(fell, cfg) == 0.0


def test_with_paddle_at_contact_a_ball_met_by_the_rim_scores_less_than_one_met_by_the_centre():
    cfg = BallControlConfig(paddle_at_contact=True)
    centre = StrokeRecord("forehand_push", (1.0, 0.0), True, hit=True, landing_xy=(-0.5, 0.0))
    centre.contact_blade = np.array([0.0, 0.0, 0.0252])  # on the face, at the blade centre
    rim = StrokeRecord("forehand_push", (1.0, 0.0), True, hit=True, landing_xy=(-0.5, 0.0))
    rim.contact_blade = np.array([0.06, 0.06, 0.0])  # 8.5 cm out, in the blade's plane: the rim
    # 0.8 exp(-d^2 / (2 0.1^2)) + 0.2 upright, d the paddle-ball distance at the contact.
    assert math.isclose(ball_reward(centre, cfg), 0.8 * math.exp(-(0.0252**2) / 0.02) + 0.2)
    assert math.isclose(ball_reward(rim, cfg), 0.8 * math.exp(-0.0072 / 0.02) + 0.2)
    # Without the setting (the shipped residual's reward) every touch scores the full paddle term.
    assert ball_reward(rim, BallControlConfig()) == 1.0


def test_the_residual_moves_the_contact_point_turns_and_retimes_the_stroke():
    from sim_backend.ballistics.flight import BallState
    from sim_backend.skill.ball_control import RESIDUAL_SCALE, StrokeChoice, apply_residual, ball_context
    from sim_backend.skill.reference import StrokeLibrary, rot_z

    lib = StrokeLibrary.load()
    stroke = lib.strokes["backhand_drive"][3]
    ball = BallState(1.0, (1.2, 0.1, 0.95), (-5.0, 0.0, -1.0), (0.0, 0.0, 0.0))
    facing = math.pi  # player 1 at +x
    base = apply_residual(
        StrokeChoice("backhand_drive", stroke, 1.0, ball, facing, np.zeros(3), None), np.zeros(4), facing
    )
    moved = apply_residual(base, np.array([1.0, -1.0, 0.5, -1.0]), facing)
    # +1 on the first axis is 0.15 m toward the net in the player's frame: -x in the world for player 1.
    c0 = rot_z(base.yaw) @ stroke.contact_pos + base.shift
    c1 = rot_z(moved.yaw) @ stroke.contact_pos + moved.shift
    np.testing.assert_allclose(c1[0:2] - c0[0:2], rot_z(facing)[0:2, 0:2] @ [0.15, -0.15], atol=1e-12)
    assert math.isclose(moved.yaw - base.yaw, 0.5 * RESIDUAL_SCALE[2])
    assert math.isclose(moved.t_contact_s - base.t_contact_s, -RESIDUAL_SCALE[3])
    # The context puts the ball in the player's frame, from the body: 0.62 m ahead, 0.1 m to its right.
    ctx = ball_context(base, 0.5, facing, np.array([1.82, 0.0]), (-1.0, 0.2))
    np.testing.assert_allclose(ctx[0:3], [0.62, -0.1, 0.95], atol=1e-6)
    np.testing.assert_allclose(ctx[3:6], [5.0, 0.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(ctx[9:11], [2.82, -0.2], atol=1e-6)
    assert ctx[11 + 3] == 1.0  # backhand_drive's place in the one-hot (SKILLS order)


def test_the_mixer_reward_is_the_papers_weights_with_the_style_term_on_touched_strokes():
    from training.mixer.config import MixerConfig, mixer_reward

    class Style:  # a discriminator that gives every stroke probability 0.25
        def probability(self, skill, window):
            return 0.25

    cfg = MixerConfig()  # 0.8 paddle, 0.8 ball, 0.2 style; no upright term
    window = np.zeros((19, 31))
    good = StrokeRecord(
        "forehand_drive", (1.0, 0.0), True, hit=True, good=True, landing_xy=(1.3, 0.0), window=window
    )
    assert math.isclose(mixer_reward(good, cfg, Style()), 0.8 + 0.8 * math.exp(-0.5) + 0.2 * 0.25)
    missed = StrokeRecord("forehand_drive", (1.0, 0.0), True, closest_m=0.2)
    assert math.isclose(mixer_reward(missed, cfg, Style()), 0.8 * math.exp(-2.0))
    fell = StrokeRecord("forehand_drive", (1.0, 0.0), True, hit=True, window=window, fell=True)
    assert math.isclose(mixer_reward(fell, cfg, Style()), 0.8)


def test_the_mixer_learns_over_the_residual_tied_to_its_tracker(tmp_path):
    import pytest

    from sim_backend.players.humanoid import BodyGroup
    from sim_backend.skill.bundle import BundleError
    from sim_backend.skill.loaders import DEFAULT_BALL_CONTROL, DEFAULT_CONTROLLER, load_controller
    from sim_backend.world.humanoid import PlayerConfig
    from sim_backend.world.physics import BallPhysics
    from training.commands.bandits import mixer
    from training.mixer.config import MixerConfig
    from training.mixer.learner import MixerLearner

    with pytest.raises(BundleError, match="nope.npz: no ball-control bundle"):
        mixer(0, DEFAULT_CONTROLLER, tmp_path / "run", 0, tmp_path / "nope.npz")
    other = tmp_path / "other_tracker.npz"
    other.write_bytes(b"another tracker")
    with pytest.raises(BundleError, match="trained with another tracker"):
        mixer(0, other, tmp_path / "run", 0, DEFAULT_BALL_CONTROL)
    with pytest.raises(BundleError, match="not a ball control"):
        MixerLearner(load_controller(None), MixerConfig(ball_control=str(DEFAULT_CONTROLLER)), tmp_path / "a")
    learner = MixerLearner(
        load_controller(None), MixerConfig(ball_control=str(DEFAULT_BALL_CONTROL)), tmp_path / "b", quiet=True
    )
    controller = learner.make_controller(BodyGroup([PlayerConfig()], [0]), BallPhysics())
    assert controller.ball_policy is learner.ball_policy and controller.ball_policy.kind == "ball_control"
    assert controller.mixer is not None  # (two tracks)


def test_a_mixer_run_is_tied_to_its_residual_on_resume_and_at_load(tmp_path):
    import hashlib

    import pytest

    from sim_backend.skill.loaders import DEFAULT_BALL_CONTROL, DEFAULT_CONTROLLER, load_mixer
    from training.commands.bandits import mixer

    out = tmp_path / "run"
    result = mixer(32, DEFAULT_CONTROLLER, out, 0, DEFAULT_BALL_CONTROL)  # one update of 32 balls
    bundle = result["bundle"]
    from sim_backend.skill.bundle import load_bundle

    manifest = load_bundle(bundle).manifest
    assert manifest["ball_control_sha256"] == hashlib.sha256(DEFAULT_BALL_CONTROL.read_bytes()).hexdigest()
    # Resuming (or exporting) the run over another residual, or none, is refused by name.
    with pytest.raises(SystemExit, match="started with ball_control="):
        mixer(0, DEFAULT_CONTROLLER, out, 0, None)
    # The runtime plays it only with the residual it learned over.
    assert load_mixer(DEFAULT_CONTROLLER, bundle) is not None
    assert load_mixer(DEFAULT_CONTROLLER, bundle, tmp_path / "no_residual.npz") is None
