"""The ball-control residual's settings and its one-step reward.

Reward, the paper's Eq. 5-7 in one-step form: 0.8 exp(-d^2 / 2 sigma_p^2) with d the closest
paddle-ball distance before the contact (0 once touched), + 0.8 exp(-e^2 / 2 sigma_l^2) with e
the landing error of a good return (0 otherwise), + 0.2 while the body stays up (the style term's
place: the motion itself is the tracked clip's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from training.drill import StrokeRecord


@dataclass(frozen=True)
class BallControlConfig:
    # Run 2's settings (docs/training_runs.md, "Runs"): run 1's std 0.3 on 256 balls per update did not learn.
    total_balls: int = 12_288
    balls_per_update: int = 512
    hidden_sizes: tuple[int, ...] = (128, 128)
    activation: str = "elu"
    action_std: float = 0.5
    learning_rate: float = 3e-4
    epochs: int = 5
    minibatch_size: int = 128
    clip: float = 0.2
    value_coef: float = 1.0
    paddle_weight: float = 0.8
    ball_weight: float = 0.8
    upright_weight: float = 0.2
    paddle_sigma_m: float = 0.1
    # The paddle term of a touched ball on the paddle-ball distance at the contact (Eq. 5 at that
    # instant: a ball met by the rim scores less than one met by the blade's centre) instead of as if 0.
    paddle_at_contact: bool = False
    landing_sigma_m: float = 0.3
    max_hits: int = 5
    checkpoint_every_updates: int = 2
    seed: int = 0
    device: str = "auto"


def ball_reward(rec: StrokeRecord, cfg: BallControlConfig) -> float:
    """The one-step reward of one ball (see the module docstring)."""
    if rec.hit:
        at_contact = cfg.paddle_at_contact and rec.contact_blade is not None
        d = float(np.linalg.norm(rec.contact_blade)) if at_contact else 0.0
    else:
        d = rec.closest_m
    r = cfg.paddle_weight * math.exp(-(d**2) / (2 * cfg.paddle_sigma_m**2)) if math.isfinite(d) else 0.0
    if rec.good:
        r += cfg.ball_weight * math.exp(-(rec.landing_error_m**2) / (2 * cfg.landing_sigma_m**2))
    if not rec.fell:
        r += cfg.upright_weight
    return r
