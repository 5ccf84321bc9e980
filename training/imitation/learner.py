"""The imitation learner: PPO on a latent-conditioned policy pi(a | s, z) with tracking, style and encoder rewards.

Per update: roll out the ImitationEnv with each env's latent z appended to its observation (z is
redrawn on the unit sphere at every episode start and, with probability `latent_switch_prob`, at any
step); reward = tracking + style (-log(1 - D)) + encoder (cosine of q(z | s, s') with z); update
the style net on reference transitions from the clips against the policy's; then PPO with ASE's
diversity term. Checkpoints (atomic) and metrics.jsonl as in training.rl.runner; resumes.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from sim_backend.skill.bundle import BundleError, load_bundle
from sim_backend.skill.motion_clip import MotionClip
from training.imitation.env import ImitationConfig, ImitationEnv
from training.imitation.features import FRAME_SIZE, ReferenceTransitions
from training.rl.checkpoint import load_checkpoint, save_checkpoint
from training.rl.config import PPOConfig
from training.rl.modules import ActorCritic
from training.rl.normalizer import RunningNormalizer
from training.rl.runner import pick_device
from training.rl.storage import RolloutStorage
from training.rl.style import (
    StyleNet,
    discriminator_loss,
    diversity_loss,
    encoder_reward,
    sample_latents,
    style_reward,
)


@dataclass(frozen=True)
class ImitationLearnerConfig:
    """Rewards, latent and style-net settings on top of PPO (paper: latent 64, GP 5, diversity 0.01, encoder 0.5)."""

    n_envs: int = 64
    total_samples: int = 2_000_000
    latent_size: int = 64
    latent_switch_prob: float = 0.01
    tracking_weight: float = 1.0
    style_weight: float = 0.5
    encoder_weight: float = 0.25
    diversity_weight: float = 0.01
    gradient_penalty: float = 5.0
    style_hidden: tuple[int, ...] = (256, 256)
    style_lr: float = 1e-4
    style_batch: int = 2048
    checkpoint_every_updates: int = 10
    # The first this many updates of a run train the critic alone (the actor held): for a run started
    # from a bundle (`init_from_bundle`), whose critic starts from nothing.
    actor_frozen_updates: int = 0
    seed: int = 0
    device: str = "auto"
    env: ImitationConfig = field(default_factory=ImitationConfig)
    ppo: PPOConfig = field(
        default_factory=lambda: PPOConfig(
            hidden_sizes=(512, 256), action_std=0.05, learning_rate=2e-4, minibatch_size=2048
        )
    )


class ImitationLearner:
    """Trains pi(a | s, z) on clips; `train()` runs to the sample budget, resuming from `run_dir`."""

    def __init__(
        self, clips: list[MotionClip], config: ImitationLearnerConfig, run_dir: str | Path, quiet=False
    ):
        self.config = config
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.quiet = quiet
        self.device = pick_device(config.device)
        torch.manual_seed(config.seed)
        self.env = ImitationEnv(config.n_envs, clips, config.env, seed=config.seed)
        self.reference = ReferenceTransitions(
            clips, self.env.clip_qvel, self.env.control_dt_s, seed=config.seed
        )
        obs_size = self.env.obs_size + config.latent_size
        ppo = config.ppo
        self.normalizer = RunningNormalizer(self.env.obs_size, ppo.obs_clip).to(self.device)
        self.policy = ActorCritic(
            obs_size, self.env.action_size, ppo.hidden_sizes, ppo.activation, ppo.action_std
        )
        self.policy.to(self.device)
        self.style = StyleNet(2 * FRAME_SIZE, config.latent_size, config.style_hidden).to(self.device)
        self.feature_norm = RunningNormalizer(2 * FRAME_SIZE, 5.0).to(self.device)
        self.optimizer = torch.optim.Adam(self.policy.parameters(), lr=ppo.learning_rate)
        self.style_optimizer = torch.optim.Adam(self.style.parameters(), lr=config.style_lr)
        self.storage = RolloutStorage(
            ppo.steps_per_env, config.n_envs, obs_size, self.env.action_size, self.device
        )
        self.generator = torch.Generator().manual_seed(config.seed)
        self.samples = self.updates = 0
        self.wall_s = 0.0
        self._load()

    # ---- checkpoints --------------------------------------------------------------------------------
    @property
    def checkpoint_path(self) -> Path:
        return self.run_dir / "checkpoint.pt"

    def _modules(self) -> dict:
        return {
            "policy": self.policy,
            "normalizer": self.normalizer,
            "style": self.style,
            "feature_norm": self.feature_norm,
            "optimizer": self.optimizer,
            "style_optimizer": self.style_optimizer,
        }

    def save(self) -> None:
        counters = {"samples": self.samples, "updates": self.updates, "wall_s": self.wall_s}
        save_checkpoint(self.checkpoint_path, self._modules(), counters, self.generator, asdict(self.config))

    def _load(self) -> None:
        counters = load_checkpoint(self.checkpoint_path, self._modules(), self.generator, self.device)
        if counters is not None:
            self.samples, self.updates, self.wall_s = (
                counters["samples"],
                counters["updates"],
                counters["wall_s"],
            )
            self._log(f"resumed at {self.samples} samples (update {self.updates})")

    def init_from_bundle(self, path: str | Path, count: float = 1e6) -> None:
        """Start this new run from a tracking bundle's actor and observation normaliser (a fine-tune of a
        shipped tracker whose run directory is gone); the critic, style net and optimisers start fresh,
        and the normaliser goes on updating as if it had seen `count` observations. The bundle must
        take this learner's observations (its latent appended) and give its actions through the same
        layers; its float16 weights are taken as stored."""
        if self.samples:
            raise ValueError(
                f"{self.run_dir}: this run has {self.samples} samples and resumes from its checkpoint; "
                "a bundle can only start a new run"
            )
        b = load_bundle(path)
        n_obs = self.env.obs_size
        if b.obs_spec.size != n_obs + self.config.latent_size or b.action_spec.size != self.env.action_size:
            raise BundleError(
                f"{path}: takes {b.obs_spec.size} observations and gives {b.action_spec.size} actions; this "
                f"learner has {n_obs} + a {self.config.latent_size}-number latent and {self.env.action_size}"
            )
        linears = [m for m in self.policy.actor if isinstance(m, torch.nn.Linear)]
        have = [tuple(w.shape) for w in b.weights]
        want = [tuple(m.weight.shape) for m in linears]
        if have != want or b.activation != self.policy.activation:
            raise BundleError(
                f"{path}: layers {have} ({b.activation}), this learner's actor {want} ({self.policy.activation})"
            )
        with torch.no_grad():
            for m, w, bias in zip(linears, b.weights, b.biases, strict=True):
                m.weight.copy_(torch.as_tensor(w, dtype=m.weight.dtype))
                m.bias.copy_(torch.as_tensor(bias, dtype=m.bias.dtype))
            norm = self.normalizer
            norm.mean.copy_(torch.as_tensor(b.obs_mean[:n_obs]))
            norm.var.copy_(torch.as_tensor(np.maximum(b.obs_std[:n_obs] ** 2 - norm.epsilon, 0.0)))
            norm.count.fill_(count)
        self._log(f"started from {path}")

    def _log(self, text: str) -> None:
        if not self.quiet:
            print(text, file=sys.stderr, flush=True)

    # ---- training -----------------------------------------------------------------------------------
    def _policy_input(self, obs: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.normalizer(obs), z], -1)

    def train(self) -> list[dict]:
        cfg, ppo, env = self.config, self.config.ppo, self.env
        dev = self.device
        n = cfg.n_envs
        obs = torch.as_tensor(env.reset(), dtype=torch.float32, device=dev)
        self.normalizer.update(obs)
        z = sample_latents(n, cfg.latent_size, self.generator).to(dev)
        features = env.motion_features()
        history = []
        per_update = ppo.steps_per_env * n
        while self.samples < cfg.total_samples:
            start = time.perf_counter()
            transitions, latents = [], []
            track_sum = style_sum = enc_sum = 0.0
            failures = 0
            with torch.no_grad():
                for _ in range(ppo.steps_per_env):
                    x = self._policy_input(obs, z)
                    dist = self.policy.distribution(x)
                    action = dist.sample()
                    result = env.step(action.cpu().numpy().astype(np.float64))
                    trans = np.concatenate([features, result.info["motion_features"]], 1)
                    t = self.feature_norm(torch.as_tensor(trans, dtype=torch.float32, device=dev))
                    r_style = style_reward(self.style, t)
                    r_enc = encoder_reward(self.style, t, z)
                    r_track = torch.as_tensor(result.reward, dtype=torch.float32, device=dev)
                    reward = (
                        cfg.tracking_weight * r_track
                        + cfg.style_weight * r_style
                        + cfg.encoder_weight * r_enc
                    )
                    done = torch.as_tensor(result.done, dtype=torch.float32, device=dev)
                    self.storage.add(
                        x, action, dist.log_prob(action).sum(-1), self.policy.value(x), reward, done
                    )
                    transitions.append(trans)
                    latents.append(z.clone())
                    track_sum += float(r_track.sum())
                    style_sum += float(r_style.sum())
                    enc_sum += float(r_enc.sum())
                    failures += int(result.info["failed"].sum())
                    obs = torch.as_tensor(result.obs, dtype=torch.float32, device=dev)
                    self.normalizer.update(obs)
                    features = env.motion_features()
                    switch = (done > 0) | (
                        torch.rand(n, generator=self.generator).to(dev) < cfg.latent_switch_prob
                    )
                    if switch.any():
                        z[switch] = sample_latents(int(switch.sum()), cfg.latent_size, self.generator).to(dev)
                self.storage.compute_returns(
                    self.policy.value(self._policy_input(obs, z)), ppo.gamma, ppo.lam
                )
            policy_trans = torch.as_tensor(np.concatenate(transitions), dtype=torch.float32, device=dev)
            self.feature_norm.update(policy_trans)
            style_stats = self._update_style(policy_trans, torch.cat(latents))
            ppo_stats = self._update_policy()
            self.samples += per_update
            self.updates += 1
            self.wall_s += time.perf_counter() - start
            m = {
                "update": self.updates,
                "samples": self.samples,
                "wall_s": round(self.wall_s, 2),
                "tracking_reward": track_sum / per_update,
                "style_reward": style_sum / per_update,
                "encoder_reward": enc_sum / per_update,
                "failures_per_1k_steps": 1000.0 * failures / per_update,
                **style_stats,
                **ppo_stats,
            }
            history.append(m)
            with open(self.run_dir / "metrics.jsonl", "a") as f:
                f.write(json.dumps(m) + "\n")
            rate = self.samples / max(self.wall_s, 1e-9)
            self._log(
                f"update {self.updates}: {self.samples} samples, tracking {m['tracking_reward']:.3f}, "
                f"style {m['style_reward']:.3f}, encoder {m['encoder_reward']:.3f}, falls/1k {m['failures_per_1k_steps']:.1f}, "
                f"{rate:.0f} samples/s, ~{(cfg.total_samples - self.samples) / max(rate, 1e-9) / 60:.0f} min left"
            )
            if self.updates % cfg.checkpoint_every_updates == 0:
                self.save()
        self.save()
        return history

    def _update_style(self, policy_trans: torch.Tensor, latents: torch.Tensor) -> dict[str, float]:
        cfg = self.config
        idx = torch.randperm(len(policy_trans), generator=self.generator)[: cfg.style_batch].to(
            policy_trans.device
        )
        ref = torch.as_tensor(
            self.reference.sample(len(idx)), dtype=torch.float32, device=policy_trans.device
        )
        loss, stats = discriminator_loss(
            self.style,
            self.feature_norm(ref),
            self.feature_norm(policy_trans[idx]),
            latents[idx],
            cfg.gradient_penalty,
        )
        self.style_optimizer.zero_grad()
        loss.backward()
        self.style_optimizer.step()
        return stats

    def _update_policy(self) -> dict[str, float]:
        cfg, ppo = self.config, self.config.ppo
        stats = {"policy_loss": 0.0, "value_loss": 0.0, "diversity_loss": 0.0}
        k = 0
        latent = cfg.latent_size
        for x, actions, old_log_probs, returns, adv in self.storage.minibatches(
            ppo.minibatch_size, ppo.epochs, self.generator
        ):
            dist = self.policy.distribution(x)
            ratio = torch.exp(dist.log_prob(actions).sum(-1) - old_log_probs)
            surrogate = torch.min(ratio * adv, torch.clamp(ratio, 1 - ppo.clip, 1 + ppo.clip) * adv)
            policy_loss = -surrogate.mean()
            value_loss = (self.policy.value(x) - returns).pow(2).mean()
            z_a = x[:, -latent:]
            z_b = sample_latents(len(x), latent, self.generator).to(x.device)
            mu_b = self.policy.actor(torch.cat([x[:, :-latent], z_b], -1))
            div = diversity_loss(dist.mean, mu_b, z_a, z_b)
            loss = policy_loss + ppo.value_coef * value_loss + cfg.diversity_weight * div
            if self.updates < cfg.actor_frozen_updates:
                loss = ppo.value_coef * value_loss  # the actor held while the critic catches up
            self.optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self.policy.parameters(), ppo.max_grad_norm)
            self.optimizer.step()
            stats["policy_loss"] += policy_loss.item()
            stats["value_loss"] += value_loss.item()
            stats["diversity_loss"] += div.item()
            k += 1
        return {key: v / max(k, 1) for key, v in stats.items()}
