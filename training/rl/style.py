"""Adversarial style and skill discovery (the paper's Eq. 1-4, after ASE): one net, two heads.

The discriminator D(s, s') scores state transitions as reference-like; its style reward for the
policy is -log(1 - D). The encoder q(z | s, s') shares the discriminator's trunk and predicts the
latent on the unit sphere; its reward, the cosine between q's prediction and the latent the policy
was given, makes distinct latents produce distinct motions. Training the discriminator uses binary
cross-entropy with a gradient penalty on reference transitions (weight 5 in the paper).
"""

from __future__ import annotations

import torch
from torch import nn

from training.rl.modules import mlp


def sample_latents(n: int, size: int, generator: torch.Generator | None = None, device=None) -> torch.Tensor:
    """Latents uniform on the unit sphere in R^size."""
    z = torch.randn(n, size, generator=generator, device=device)
    return z / z.norm(dim=-1, keepdim=True).clamp_min(1e-12)


class StyleNet(nn.Module):
    """Shared trunk over (s, s'), a logit head (discriminator) and a unit-vector head (encoder)."""

    def __init__(
        self, transition_size: int, latent_size: int, hidden: tuple[int, ...] = (1024, 512), activation="relu"
    ):
        super().__init__()
        self.trunk = mlp((transition_size, *hidden), activation)
        self.trunk_act = nn.ReLU() if activation == "relu" else nn.ELU()
        self.logit = nn.Linear(hidden[-1], 1)
        self.encoder = nn.Linear(hidden[-1], latent_size)

    def features(self, transitions: torch.Tensor) -> torch.Tensor:
        return self.trunk_act(self.trunk(transitions))

    def discriminate(self, transitions: torch.Tensor) -> torch.Tensor:
        """Logits (n,) of 'this transition comes from the reference motion'."""
        return self.logit(self.features(transitions)).squeeze(-1)

    def encode(self, transitions: torch.Tensor) -> torch.Tensor:
        """Predicted latents (n, latent_size) on the unit sphere."""
        e = self.encoder(self.features(transitions))
        return e / e.norm(dim=-1, keepdim=True).clamp_min(1e-12)


def style_reward(net: StyleNet, transitions: torch.Tensor) -> torch.Tensor:
    """-log(1 - D(s, s')) with D = sigmoid(logit): large when the policy's motion passes as reference."""
    with torch.no_grad():
        return -torch.nn.functional.logsigmoid(-net.discriminate(transitions))


def encoder_reward(net: StyleNet, transitions: torch.Tensor, latents: torch.Tensor) -> torch.Tensor:
    """Cosine between the encoder's predicted latent and the latent the policy acted on (in [-1, 1])."""
    with torch.no_grad():
        return (net.encode(transitions) * latents).sum(-1)


def discriminator_loss(
    net: StyleNet,
    reference: torch.Tensor,
    policy: torch.Tensor,
    policy_latents: torch.Tensor,
    gradient_penalty: float = 5.0,
    encoder_weight: float = 0.5,
) -> tuple[torch.Tensor, dict[str, float]]:
    """BCE (reference 1, policy 0) + gradient penalty on reference inputs + the encoder's latent loss."""
    reference = reference.detach().requires_grad_(True)
    ref_logits = net.discriminate(reference)
    pol_logits = net.discriminate(policy.detach())
    bce = nn.functional.binary_cross_entropy_with_logits
    loss_d = bce(ref_logits, torch.ones_like(ref_logits)) + bce(pol_logits, torch.zeros_like(pol_logits))
    (grad,) = torch.autograd.grad(ref_logits.sum(), reference, create_graph=True)
    penalty = grad.pow(2).sum(-1).mean()
    # The encoder learns from the policy's transitions, where the latent that caused them is known.
    loss_e = -(net.encode(policy.detach()) * policy_latents).sum(-1).mean()
    loss = loss_d + gradient_penalty * penalty + encoder_weight * loss_e
    stats = {
        "disc_loss": loss_d.item(),
        "grad_penalty": penalty.item(),
        "encoder_loss": loss_e.item(),
        "disc_ref_acc": (ref_logits > 0).float().mean().item(),
        "disc_policy_acc": (pol_logits < 0).float().mean().item(),
    }
    return loss, stats


def diversity_loss(
    means_a: torch.Tensor, means_b: torch.Tensor, z_a: torch.Tensor, z_b: torch.Tensor
) -> torch.Tensor:
    """ASE's diversity term: action means of two latents should differ as much as the latents do.

    (D_KL-free form: ((||mu_a - mu_b|| / ||z_a - z_b||) - 1)^2 penalises collapsing latents onto one motion.)
    """
    action_gap = (means_a - means_b).pow(2).mean(-1)
    latent_gap = 0.5 * (1.0 - (z_a * z_b).sum(-1))
    return (action_gap / latent_gap.clamp_min(1e-6) - 1.0).pow(2).mean()
