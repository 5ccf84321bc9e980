"""The vector-environment contract: N envs stepped together, reset by index, auto-reset when done."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


@dataclass
class StepResult:
    """What `VecEnv.step` returns. Envs that finished are reset before returning; `obs` is their first one."""

    obs: np.ndarray  # (n, obs_size) float32 (or (n, players, obs_size))
    reward: np.ndarray  # (n,) or (n, players)
    done: np.ndarray  # (n,) bool
    info: dict[str, np.ndarray]


class VecEnv(ABC):
    """`reset(ids)` -> observations of those envs; `step(actions)` -> StepResult for all envs."""

    n_envs: int
    obs_size: int
    action_size: int

    @abstractmethod
    def reset(self, ids: np.ndarray | None = None) -> np.ndarray: ...

    @abstractmethod
    def step(self, actions: np.ndarray) -> StepResult: ...

    def _ids(self, ids: np.ndarray | None) -> np.ndarray:
        if ids is None:
            return np.arange(self.n_envs)
        raw = np.asarray(ids)
        if raw.size and not np.issubdtype(raw.dtype, np.integer):
            # A boolean mask (e.g. `done`) or floats would silently become indices 0/1 or truncate.
            raise ValueError(
                f"env ids must be integer indices, got dtype {raw.dtype} (use np.nonzero(mask)[0])"
            )
        ids = raw.astype(np.int64).ravel()
        if ids.size and (ids.min() < 0 or ids.max() >= self.n_envs):
            raise ValueError(f"env ids must be in [0, {self.n_envs}), got {ids.tolist()}")
        if len(np.unique(ids)) != len(ids):
            raise ValueError(f"env ids must be unique, got {ids.tolist()}")
        return ids

    def _check_actions(self, actions: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != shape:
            raise ValueError(f"actions must have shape {shape}, got {actions.shape}")
        if not np.all(np.isfinite(actions)):
            bad = np.argwhere(~np.isfinite(actions))[0].tolist()
            raise ValueError(f"actions hold a non-finite value at index {bad}")
        return actions
