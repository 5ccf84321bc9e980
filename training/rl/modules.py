"""Actor-critic networks: MLPs with a fixed-std Gaussian policy, as the paper's policies."""

from __future__ import annotations

import torch
from torch import nn

ACTIVATIONS = {"relu": nn.ReLU, "elu": nn.ELU, "tanh": nn.Tanh}


def mlp(sizes: tuple[int, ...], activation: str) -> nn.Sequential:
    """Linear layers of `sizes`, the activation between them, none after the last."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(ACTIVATIONS[activation]())
    return nn.Sequential(*layers)


class ActorCritic(nn.Module):
    """Policy mean and value from normalised observations; the action std is fixed (not learned)."""

    def __init__(self, obs_size: int, action_size: int, hidden: tuple[int, ...], activation: str, std: float):
        super().__init__()
        self.activation = activation
        self.actor = mlp((obs_size, *hidden, action_size), activation)
        self.critic = mlp((obs_size, *hidden, 1), activation)
        self.register_buffer("std", torch.full((action_size,), float(std)))
        # Small initial actions: the policy starts near the mean action (e.g. the reference pose).
        with torch.no_grad():
            self.actor[-1].weight.mul_(0.01)
            self.actor[-1].bias.zero_()

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(self.actor(obs), self.std)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(obs).squeeze(-1)
