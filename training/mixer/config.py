"""The mixer's settings and its one-step reward (the module docstring of training.mixer.learner says what
each term is).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from sim_backend.skill.motion_clip import load_clip
from sim_backend.skill.reference import DEFAULT_MOTIONS
from training.ball_control.config import BallControlConfig
from training.drill import StrokeRecord
from training.motions.discriminators import TestDiscriminators


@dataclass(frozen=True)
class MixerConfig(BallControlConfig):
    total_balls: int = 12_288
    style_weight: float = 0.2
    upright_weight: float = 0.0
    style_l2: float = 1.0
    # The ball-control residual the mixer learns over ("": the analytic ball control alone). The
    # runtime plays the mixer with the residual tied to the same tracker, so it should learn with it.
    ball_control: str = ""


def style_discriminators(l2: float, motions: Path = DEFAULT_MOTIONS) -> TestDiscriminators:
    """Per-skill logistic discriminators on the clips (the training side's: see training.mixer.learner)."""
    entries = json.loads((motions / "manifest.json").read_text())["clips"]
    return TestDiscriminators([load_clip(motions / e["file"]) for e in entries], l2=l2)


def mixer_reward(rec: StrokeRecord, cfg: MixerConfig, style: TestDiscriminators) -> float:
    d = 0.0 if rec.hit else rec.closest_m
    r = cfg.paddle_weight * math.exp(-(d**2) / (2 * cfg.paddle_sigma_m**2)) if math.isfinite(d) else 0.0
    if rec.good:
        r += cfg.ball_weight * math.exp(-(rec.landing_error_m**2) / (2 * cfg.landing_sigma_m**2))
    if rec.hit and rec.window is not None and not rec.fell:
        r += cfg.style_weight * style.probability(rec.skill, rec.window)
    return r
