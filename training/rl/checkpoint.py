"""Checkpoints: modules' state, counters and the random stream in one file, written atomically."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch


def save_checkpoint(
    path: Path, modules: dict[str, Any], counters: dict[str, Any], generator: torch.Generator, config: dict
) -> None:
    """Write `path` via a temporary file and a rename, so a crash mid-write leaves the previous checkpoint."""
    state = {name: m.state_dict() for name, m in modules.items()}
    state |= {"counters": counters, "generator": generator.get_state(), "config": config}
    tmp = path.with_suffix(".pt.tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


def load_checkpoint(
    path: Path, modules: dict[str, Any], generator: torch.Generator, device: torch.device
) -> dict[str, Any] | None:
    """Restore `modules` and `generator` from `path`; returns the saved counters, or None without a checkpoint."""
    if not path.exists():
        return None
    state = torch.load(path, map_location=device, weights_only=False)
    for name, m in modules.items():
        m.load_state_dict(state[name])
    generator.set_state(state["generator"])
    return state["counters"]


def saved_config(path: Path) -> dict[str, Any] | None:
    """The config a checkpoint was written with (as `save_checkpoint` stored it), or None without one."""
    if not path.exists():
        return None
    return torch.load(path, map_location="cpu", weights_only=False)["config"]
