"""The mixer's joint-wise blend (the paper's Eq. 8), the baselines' modes and humanoid serves."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_backend.ballistics.flight import BallState
from sim_backend.ballistics.launcher import BallLauncher, LaunchSpec
from sim_backend.players.humanoid import BodyGroup
from sim_backend.skill.controller import SkillController
from sim_backend.skill.loaders import load_controller
from sim_backend.skill.mixer import MIXER_GROUPS, blend_weights, mixer_groups
from sim_backend.skill.reference import StrokeLibrary
from sim_backend.world.humanoid import PlayerConfig, joint_names
from sim_backend.world.physics import BallPhysics


def _sigmoid(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


@pytest.mark.parametrize("hand", ["right", "left"])
def test_mixer_groups_follow_the_playing_arm(hand):
    other = "left" if hand == "right" else "right"
    groups = dict(zip(joint_names(PlayerConfig(hand)), mixer_groups(PlayerConfig(hand)), strict=True))
    names = {g: i for i, g in enumerate(MIXER_GROUPS)}
    assert groups[f"{hand}_shoulder_x"] == names["shoulder"] and groups[f"{hand}_elbow"] == names["elbow"]
    assert groups[f"{hand}_wrist_z"] == names["wrist"]
    assert groups[f"{other}_shoulder_y"] == names["torso"] and groups["abdomen_x"] == names["torso"]
    assert groups["right_knee"] == names["legs"] and groups["left_ankle_y"] == names["legs"]


def test_blend_weights_by_hand():
    zero = blend_weights(np.zeros(10), 0.0)
    np.testing.assert_allclose(zero, _sigmoid(-2.0))  # mostly the commanded skill
    a = np.array([1.0, 0.5, 0.0, -1.0, 3.0, 0.0, 1.0, 0.0, 0.0, -2.0])  # out-of-range entries clip to +-1
    got = blend_weights(a, 0.3)
    want = [_sigmoid(4 * 1.0 - 2), _sigmoid(4 * 0.5 - 2 + 4), _sigmoid(-2), _sigmoid(-6), _sigmoid(2 - 4)]
    np.testing.assert_allclose(got, want)


class _Fixed:
    def __init__(self, action):
        self.action = np.asarray(action, float)

    def act(self, ctx):
        assert ctx.shape == (1, 32)
        return self.action[None]


def _first_tick(mode: dict, ball: BallState, skill: str):
    config = PlayerConfig()
    lib = StrokeLibrary.load(config=config)
    group = BodyGroup([config], [0])
    ctl = SkillController(load_controller(None), lib, BallPhysics(), 0, group.world.players[0], 0.0, **mode)
    group.reset()
    ctl.reset(0.0, group.data)
    assert ctl.plan(ball, False, (0.8, 0.2), skill, 0.0)
    ctl.act(0.0, group.data, group.paddle(0))
    return ctl, group.data.ctrl[group.world.players[0].actuator_ids].copy()


def _ball_on_the_backhand_side():
    rng = np.random.default_rng(3)
    launcher = BallLauncher(
        0, LaunchSpec(landing_y_m=(0.35, 0.45), landing_depth_m=(0.9, 1.0)), BallPhysics()
    )
    shot = launcher.sample(rng)
    return BallState(0.0, tuple(shot.pos), tuple(shot.vel), tuple(shot.spin))


def test_the_mixer_blends_the_two_tracks_pd_targets_joint_by_joint():
    ball = _ball_on_the_backhand_side()
    # The two strokes alone, each from the same fresh state: the commanded skill's and the universal one.
    skill_ctl, skill_ctrl = _first_tick({}, ball, "backhand_push")
    universal_ctl, universal_ctrl = _first_tick({"skills": "universal"}, ball, "backhand_push")
    assert skill_ctl.choice.skill == "backhand_push" and universal_ctl.choice.skill != "backhand_push"
    level = np.array([1.0, 0.5, 0.0, -0.5, -1.0])
    mixed_ctl, mixed = _first_tick(
        {"mixer": _Fixed(np.concatenate([level, np.zeros(5)]))}, ball, "backhand_push"
    )
    phi = np.array([_sigmoid(4 * x - 2) for x in level])[mixer_groups(PlayerConfig())]
    np.testing.assert_allclose(mixed, phi * universal_ctrl + (1 - phi) * skill_ctrl, atol=1e-9)
    assert [t.choice.skill for t in mixed_ctl.tracks] == [skill_ctl.choice.skill, universal_ctl.choice.skill]


def test_the_universal_baseline_ignores_the_command_and_explicit_transitions_switch_at_once():
    ball = _ball_on_the_backhand_side()
    universal, _ = _first_tick({"skills": "universal"}, ball, "forehand_drive")
    assert universal.choice.skill.startswith("backhand")  # the rule table's pick for a ball to the left
    et, _ = _first_tick({"transition": "explicit"}, ball, "forehand_drive")
    blended, _ = _first_tick({}, ball, "forehand_drive")
    assert et.reference.blend_s <= 1e-3 < 0.25 <= blended.reference.blend_s


def test_two_humanoids_serve_legally():
    from sim_backend.match.loop import simulate
    from sim_backend.settings import MatchSettings, PlayerSpec

    rec = simulate(
        MatchSettings(
            mode="rally", points=4, seed=0, players=(PlayerSpec("humanoid"), PlayerSpec("humanoid"))
        )
    )
    legal = 0
    events = rec.events
    for i, e in enumerate(events):
        if e["kind"] != "serve":
            continue
        server = e["player"]
        rest = [x for x in events[i + 1 :] if x["kind"] in ("hit", "bounce", "serve", "fault", "point")]
        bounces = [x for x in rest[:4] if x["kind"] == "bounce"]
        hits = [x for x in rest[:1] if x["kind"] == "hit" and x["player"] == server]
        own = -1.0 if server == 0 else 1.0
        if hits and len(bounces) >= 2 and bounces[0]["pos"][0] * own > 0 and bounces[1]["pos"][0] * own < 0:
            legal += 1
    assert legal >= 2, events[:20]


def _bundle(tmp_path, kind: str, obs_size: int, name: str = "m.npz"):
    from sim_backend.skill.bundle import Segment, Spec, save_bundle
    from sim_backend.skill.mixer import MIXER_CONTEXT

    manifest = {
        "name": name, "kind": kind, "skill": None, "control_hz": 30.0,
        "obs_spec": (MIXER_CONTEXT if obs_size == MIXER_CONTEXT.size else Spec((Segment("x", obs_size),))).to_json(),
        "action_spec": Spec((Segment("blend", 10),)).to_json(),
        "activation": "relu", "output": "identity", "tracker_sha256": "0" * 64,
    }  # fmt: skip
    rng = np.random.default_rng(0)
    return save_bundle(tmp_path / name, manifest, np.zeros(obs_size), np.ones(obs_size), 5.0,
                       [rng.normal(size=(8, obs_size)), rng.normal(size=(10, 8))], [np.zeros(8), np.zeros(10)])  # fmt: skip


def test_bad_mixer_bundles_are_refused_by_name(tmp_path):
    from sim_backend.skill.bundle import BundleError, load_bundle
    from sim_backend.skill.loaders import load_mixer

    wrong_kind = _bundle(tmp_path, "ball_control", 32, "kind.npz")
    with pytest.raises(BundleError, match="'ball_control' bundle where a 'mixer' one belongs"):
        load_mixer(None, wrong_kind)
    wrong_obs = _bundle(tmp_path, "mixer", 20, "obs.npz")
    with pytest.raises(BundleError, match="the mixer"):
        load_mixer(None, wrong_obs)
    # A mixer trained with another tracker is not used (None), and one given directly is still checked.
    assert load_mixer(None, _bundle(tmp_path, "mixer", 32, "other.npz")) is None
    assert load_mixer(None, tmp_path / "absent.npz") is None
    group = BodyGroup([PlayerConfig()], [0])
    with pytest.raises(BundleError, match="the mixer"):
        SkillController(load_controller(None), StrokeLibrary.load(), BallPhysics(), 0, group.world.players[0], 0.0,
                        mixer=load_bundle(wrong_obs))  # fmt: skip
    with pytest.raises(ValueError, match="skills must be"):
        SkillController(load_controller(None), StrokeLibrary.load(), BallPhysics(), 0, group.world.players[0], 0.0,
                        skills="forehand")  # fmt: skip
