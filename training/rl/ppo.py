"""The PPO update: clipped surrogate, value regression, gradient clipping."""

from __future__ import annotations

import torch

from training.rl.config import PPOConfig
from training.rl.modules import ActorCritic
from training.rl.storage import RolloutStorage


class PPO:
    def __init__(self, policy: ActorCritic, config: PPOConfig) -> None:
        self.policy = policy
        self.config = config
        self.optimizer = torch.optim.Adam(policy.parameters(), lr=config.learning_rate)

    def update(self, storage: RolloutStorage, generator: torch.Generator) -> dict[str, float]:
        cfg = self.config
        stats = {"policy_loss": 0.0, "value_loss": 0.0, "clip_fraction": 0.0}
        n = 0
        for obs, actions, old_log_probs, returns, advantages in storage.minibatches(
            cfg.minibatch_size, cfg.epochs, generator
        ):
            dist = self.policy.distribution(obs)
            log_probs = dist.log_prob(actions).sum(-1)
            ratio = torch.exp(log_probs - old_log_probs)
            surrogate = torch.min(
                ratio * advantages, torch.clamp(ratio, 1 - cfg.clip, 1 + cfg.clip) * advantages
            )
            policy_loss = -surrogate.mean()
            value_loss = (self.policy.value(obs) - returns).pow(2).mean()
            loss = policy_loss + cfg.value_coef * value_loss
            self.optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self.policy.parameters(), cfg.max_grad_norm)
            self.optimizer.step()
            stats["policy_loss"] += policy_loss.item()
            stats["value_loss"] += value_loss.item()
            stats["clip_fraction"] += float(((ratio - 1).abs() > cfg.clip).float().mean())
            n += 1
        return {k: v / max(n, 1) for k, v in stats.items()}
