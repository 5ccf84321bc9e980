"""Rollout storage with generalised advantage estimation."""

from __future__ import annotations

import torch


class RolloutStorage:
    """T steps of N envs: observations, actions, log-probs, values, rewards, dones; then GAE returns."""

    def __init__(
        self, steps: int, n_envs: int, obs_size: int, action_size: int, device: torch.device
    ) -> None:
        self.steps, self.n_envs = steps, n_envs
        z = lambda *s: torch.zeros(*s, device=device)  # noqa: E731
        self.obs = z(steps, n_envs, obs_size)
        self.actions = z(steps, n_envs, action_size)
        self.log_probs = z(steps, n_envs)
        self.values = z(steps, n_envs)
        self.rewards = z(steps, n_envs)
        self.dones = z(steps, n_envs)
        self.advantages = z(steps, n_envs)
        self.returns = z(steps, n_envs)
        self.t = 0

    def add(self, obs, actions, log_probs, values, rewards, dones) -> None:
        i = self.t
        self.obs[i], self.actions[i], self.log_probs[i] = obs, actions, log_probs
        self.values[i], self.rewards[i], self.dones[i] = values, rewards, dones
        self.t += 1

    def compute_returns(self, last_values: torch.Tensor, gamma: float, lam: float) -> None:
        """GAE(lambda); a done step does not bootstrap from the next (the env was reset)."""
        gae = torch.zeros_like(last_values)
        for i in reversed(range(self.steps)):
            next_values = last_values if i == self.steps - 1 else self.values[i + 1]
            not_done = 1.0 - self.dones[i]
            delta = self.rewards[i] + gamma * next_values * not_done - self.values[i]
            gae = delta + gamma * lam * not_done * gae
            self.advantages[i] = gae
        self.returns = self.advantages + self.values
        self.t = 0

    def minibatches(self, size: int, epochs: int, generator: torch.Generator):
        """Shuffled minibatches over all T x N samples, `epochs` times; advantages normalised per batch."""
        n = self.steps * self.n_envs
        flat = lambda x: x.reshape(n, *x.shape[2:])  # noqa: E731
        obs, actions, log_probs = flat(self.obs), flat(self.actions), flat(self.log_probs)
        returns, advantages = flat(self.returns), flat(self.advantages)
        advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        for _ in range(epochs):
            order = torch.randperm(n, generator=generator, device="cpu").to(obs.device)
            for start in range(0, n, size):
                idx = order[start : start + size]
                yield obs[idx], actions[idx], log_probs[idx], returns[idx], advantages[idx]
