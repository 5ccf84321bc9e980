"""Style discriminator and latent encoder: the losses' parts against hand computations; they learn."""

from __future__ import annotations

import math

import torch

from training.rl.style import (
    StyleNet,
    discriminator_loss,
    diversity_loss,
    encoder_reward,
    sample_latents,
    style_reward,
)


def test_latents_lie_on_the_unit_sphere():
    z = sample_latents(1000, 64, torch.Generator().manual_seed(0))
    assert torch.allclose(z.norm(dim=-1), torch.ones(1000), atol=1e-6)
    assert z.mean(0).abs().max() < 0.1  # no preferred direction


def test_style_reward_is_minus_log_one_minus_d():
    net = StyleNet(4, 3, hidden=(8,))
    x = torch.randn(5, 4)
    d = torch.sigmoid(net.discriminate(x)).detach()
    assert torch.allclose(style_reward(net, x), -torch.log(1 - d), atol=1e-6)


def test_gradient_penalty_is_the_squared_input_gradient_norm():
    # The penalty must equal ||d logit / d x||^2 at the reference input: check it by central differences
    # (in float64, so the differences are exact to ~1e-8).
    torch.manual_seed(0)
    net = StyleNet(3, 2, hidden=(16,)).double()
    ref = torch.randn(1, 3, dtype=torch.float64)
    z = sample_latents(1, 2).double()
    _, stats = discriminator_loss(net, ref, torch.randn(1, 3, dtype=torch.float64), z, gradient_penalty=1.0)
    eps = 1e-4
    grad = []
    for k in range(3):
        e = torch.zeros(1, 3, dtype=torch.float64)
        e[0, k] = eps
        grad.append(((net.discriminate(ref + e) - net.discriminate(ref - e)) / (2 * eps)).item())
    assert math.isclose(stats["grad_penalty"], sum(g * g for g in grad), rel_tol=1e-3)


def test_discriminator_separates_and_encoder_recovers_latents():
    torch.manual_seed(0)
    net = StyleNet(6, 2, hidden=(64, 64))
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    for _ in range(300):
        ref = torch.randn(256, 6) + 2.0
        z = sample_latents(256, 2)
        # "Policy" transitions carry their latent in the first two coordinates.
        pol = torch.cat([3 * z, torch.randn(256, 4)], -1)
        loss, stats = discriminator_loss(net, ref, pol, z, gradient_penalty=0.1)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert stats["disc_ref_acc"] > 0.9 and stats["disc_policy_acc"] > 0.9
    z = sample_latents(512, 2)
    pol = torch.cat([3 * z, torch.randn(512, 4)], -1)
    assert encoder_reward(net, pol, z).mean() > 0.9  # cosine close to 1


def test_diversity_loss_zero_when_action_gap_matches_latent_gap():
    z_a = torch.tensor([[1.0, 0.0]])
    z_b = torch.tensor([[0.0, 1.0]])  # latent gap 0.5 * (1 - 0) = 0.5
    mu_a = torch.zeros(1, 2)
    mu_b = torch.tensor([[1.0, 0.0]])  # mean squared gap (1 + 0) / 2 = 0.5
    assert diversity_loss(mu_a, mu_b, z_a, z_b).item() == 0.0
    assert diversity_loss(mu_a, mu_a, z_a, z_b).item() == 1.0  # collapsed: (0 / 0.5 - 1)^2
