"""Every hyperparameter of a PPO run, in one typed config (defaults from the paper where it states them)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field


@dataclass(frozen=True)
class PPOConfig:
    """PPO and network settings. The paper: gamma 0.99, lambda 0.95, clip 0.2, fixed action std."""

    hidden_sizes: tuple[int, ...] = (1024, 512)
    activation: str = "relu"
    action_std: float = 0.1
    gamma: float = 0.99
    lam: float = 0.95
    clip: float = 0.2
    learning_rate: float = 3e-4
    epochs: int = 5
    minibatch_size: int = 4096
    value_coef: float = 1.0
    max_grad_norm: float = 1.0
    steps_per_env: int = 32
    obs_clip: float = 5.0

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class RunConfig:
    """How long to train and where to keep checkpoints."""

    total_samples: int = 1_000_000
    checkpoint_every_updates: int = 20
    log_every_updates: int = 1
    seed: int = 0
    device: str = "auto"  # "auto": CUDA when present, else CPU
    ppo: PPOConfig = field(default_factory=PPOConfig)
