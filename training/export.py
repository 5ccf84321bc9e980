"""Export a trained actor and its observation normaliser to a bundle sim_backend runs with numpy."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from sim_backend.skill.bundle import Spec, save_bundle
from training.rl.modules import ActorCritic
from training.rl.normalizer import RunningNormalizer


def export_actor(
    path: str | Path,
    policy: ActorCritic,
    normalizer: RunningNormalizer,
    obs_spec: Spec,
    action_spec: Spec,
    manifest: dict[str, Any],
    output: str = "identity",
    dtype: type = np.float16,
) -> Path:
    """Write the actor's deterministic mean as a bundle (see sim_backend.skill.bundle for the format)."""
    linears = [m for m in policy.actor if isinstance(m, torch.nn.Linear)]
    weights = [m.weight.detach().cpu().double().numpy() for m in linears]
    biases = [m.bias.detach().cpu().double().numpy() for m in linears]
    full = {
        **manifest,
        "obs_spec": obs_spec.to_json(),
        "action_spec": action_spec.to_json(),
        "activation": policy.activation,
        "output": output,
    }
    return save_bundle(
        path,
        full,
        normalizer.mean.cpu().numpy(),
        normalizer.std.cpu().numpy(),
        normalizer.clip,
        weights,
        biases,
        dtype=dtype,
    )
