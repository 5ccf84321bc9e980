"""The imitation learner runs end to end, resumes, and exports a bundle numpy runs like torch (with z)."""

from __future__ import annotations

import numpy as np
import torch

from sim_backend.skill.bundle import Segment, Spec, load_bundle
from tests.training.test_imitation_env import _arm_swing_clip
from training.commands.imitate import with_latent
from training.export import export_actor
from training.imitation.env import ACTION_SPEC, OBS_SPEC
from training.imitation.learner import ImitationLearner, ImitationLearnerConfig
from training.rl.config import PPOConfig

SMALL = PPOConfig(hidden_sizes=(32, 32), action_std=0.05, minibatch_size=256, steps_per_env=8, epochs=2)


def test_learner_trains_resumes_and_exports(tmp_path):
    clips = [_arm_swing_clip(0.3), _arm_swing_clip(0.5)]
    cfg = ImitationLearnerConfig(n_envs=8, total_samples=128, latent_size=4, style_hidden=(32,), ppo=SMALL)
    learner = ImitationLearner(clips, cfg, tmp_path, quiet=True)
    history = learner.train()
    assert [h["samples"] for h in history] == [64, 128]
    for h in history:
        assert 0.0 < h["tracking_reward"] <= 1.0  # weights sum to 1, each term in (0, 1]
        assert h["style_reward"] > 0.0  # -log(1 - D) > 0 for any D in (0, 1)
        assert -1.0 <= h["encoder_reward"] <= 1.0  # a cosine
    more = ImitationLearner(
        clips, ImitationLearnerConfig(**{**cfg.__dict__, "total_samples": 192}), tmp_path, quiet=True
    )
    assert more.samples == 128
    assert [h["samples"] for h in more.train()] == [192]

    spec = Spec((*OBS_SPEC.segments, Segment("latent", 4)))
    path = export_actor(
        tmp_path / "b.npz",
        more.policy,
        with_latent(more),
        spec,
        ACTION_SPEC,
        {"name": "t", "kind": "imitation", "skill": None, "control_hz": 30.0},
        dtype=np.float32,
    )
    bundle = load_bundle(path)
    obs = np.random.default_rng(0).normal(size=(5, OBS_SPEC.size))
    z = np.random.default_rng(1).normal(size=(5, 4))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    with torch.no_grad():
        x = torch.cat(
            [
                more.normalizer(torch.as_tensor(obs, dtype=torch.float32)),
                torch.as_tensor(z, dtype=torch.float32),
            ],
            -1,
        )
        expected = more.policy.actor(x).double().numpy()
    assert np.max(np.abs(bundle.act(np.concatenate([obs, z], 1)) - expected)) < 1e-5


def test_command_line_settings_override_the_config():
    import pytest

    from training.commands.common import apply_overrides

    cfg = apply_overrides(["style_lr=2e-5", "style_hidden=[64, 32]"], ImitationLearnerConfig())
    assert cfg.style_lr == 2e-5 and cfg.style_hidden == (64, 32)
    assert cfg.encoder_weight == ImitationLearnerConfig().encoder_weight  # untouched
    with pytest.raises(SystemExit, match="unknown setting"):
        apply_overrides(["bogus=1"], ImitationLearnerConfig())


def _bundle_of(learner, path, latent):
    spec = Spec((*OBS_SPEC.segments, Segment("latent", latent)))
    manifest = {"name": "t", "kind": "imitation", "skill": None, "control_hz": 30.0}
    return export_actor(path, learner.policy, with_latent(learner), spec, ACTION_SPEC, manifest)


def test_a_new_run_starts_from_a_bundle_and_acts_as_the_bundle_does(tmp_path):
    import pytest

    from sim_backend.skill.bundle import BundleError

    clips = [_arm_swing_clip(0.3), _arm_swing_clip(0.5)]
    cfg = ImitationLearnerConfig(n_envs=8, total_samples=64, latent_size=4, style_hidden=(32,), ppo=SMALL)
    source = ImitationLearner(clips, cfg, tmp_path / "a", quiet=True)
    source.train()
    path = _bundle_of(source, tmp_path / "a.npz", 4)  # float16, as shipped
    fresh = ImitationLearner(
        clips, ImitationLearnerConfig(**{**cfg.__dict__, "seed": 7}), tmp_path / "b", quiet=True
    )
    obs = np.random.default_rng(0).normal(size=(5, OBS_SPEC.size))
    z = np.random.default_rng(1).normal(size=(5, 4))
    z /= np.linalg.norm(z, axis=1, keepdims=True)

    def actions(learner):
        with torch.no_grad():
            x = torch.cat([learner.normalizer(torch.as_tensor(obs, dtype=torch.float32)),
                           torch.as_tensor(z, dtype=torch.float32)], -1)  # fmt: skip
            return learner.policy.actor(x).double().numpy()

    bundle = load_bundle(path)
    want = bundle.act(np.concatenate([obs, z], 1))
    assert np.max(np.abs(actions(fresh) - want)) > 1e-3  # another seed: another actor
    fresh.init_from_bundle(path)
    assert np.max(np.abs(actions(fresh) - want)) < 1e-5
    # A run with samples resumes from its own checkpoint instead.
    with pytest.raises(ValueError, match="resumes from its checkpoint"):
        source.init_from_bundle(path)
    # A bundle of other layers is named, not loaded.
    wide = ImitationLearner(
        clips,
        ImitationLearnerConfig(
            **{**cfg.__dict__, "ppo": PPOConfig(**{**SMALL.__dict__, "hidden_sizes": (16, 16)})}
        ),
        tmp_path / "c",
        quiet=True,
    )
    with pytest.raises(BundleError, match="layers"):
        wide.init_from_bundle(path)
    # A bundle for another latent size is named too.
    other = ImitationLearner(
        clips, ImitationLearnerConfig(**{**cfg.__dict__, "latent_size": 8}), tmp_path / "d", quiet=True
    )
    with pytest.raises(BundleError, match="observations"):
        other.init_from_bundle(path)


def test_the_first_updates_can_train_the_critic_alone(tmp_path):
    clips = [_arm_swing_clip(0.3), _arm_swing_clip(0.5)]
    cfg = ImitationLearnerConfig(
        n_envs=8, total_samples=128, latent_size=4, style_hidden=(32,), ppo=SMALL, actor_frozen_updates=2
    )
    learner = ImitationLearner(clips, cfg, tmp_path, quiet=True)
    actor0 = [p.detach().clone() for p in learner.policy.actor.parameters()]
    critic0 = [p.detach().clone() for p in learner.policy.critic.parameters()]
    learner.train()  # two updates of 64 samples: both with the actor held
    assert all(torch.equal(a, p) for a, p in zip(actor0, learner.policy.actor.parameters(), strict=True))
    assert any(
        not torch.equal(c, p) for c, p in zip(critic0, learner.policy.critic.parameters(), strict=True)
    )
    more = ImitationLearner(
        clips, ImitationLearnerConfig(**{**cfg.__dict__, "total_samples": 192}), tmp_path, quiet=True
    )
    more.train()  # the third update trains the actor
    assert any(not torch.equal(a, p) for a, p in zip(actor0, more.policy.actor.parameters(), strict=True))
