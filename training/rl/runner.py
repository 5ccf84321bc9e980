"""The on-policy runner: collect rollouts from a batched env, update with PPO, log, checkpoint, resume.

The env contract is training.envs.VecEnv (obs (n, obs), reward (n,), done (n,)). A run directory
holds `checkpoint.pt` (written atomically every few updates; a run started on a directory that has
one resumes from it) and `metrics.jsonl` (one line per update: samples, wall-clock, rewards, losses).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from training.rl.checkpoint import load_checkpoint, save_checkpoint
from training.rl.config import RunConfig
from training.rl.modules import ActorCritic
from training.rl.normalizer import RunningNormalizer
from training.rl.ppo import PPO
from training.rl.storage import RolloutStorage


def pick_device(name: str) -> torch.device:
    """CUDA when present ("auto"), else the CPU, where torch gets one thread: the simulator has the others,
    and two-core machines ran small layers 50x slower with torch's thread pool fighting MuJoCo's."""
    device = torch.device(("cuda" if torch.cuda.is_available() else "cpu") if name == "auto" else name)
    if device.type == "cpu":
        torch.set_num_threads(1)
    return device


class OnPolicyRunner:
    """Trains an ActorCritic on `env` until `config.total_samples`, resumable from `run_dir`."""

    def __init__(self, env, config: RunConfig, run_dir: str | Path, quiet: bool = False) -> None:
        self.env = env
        self.config = config
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.quiet = quiet
        self.device = pick_device(config.device)
        torch.manual_seed(config.seed)
        ppo = config.ppo
        self.normalizer = RunningNormalizer(env.obs_size, ppo.obs_clip).to(self.device)
        self.policy = ActorCritic(
            env.obs_size, env.action_size, ppo.hidden_sizes, ppo.activation, ppo.action_std
        )
        self.policy.to(self.device)
        self.ppo = PPO(self.policy, ppo)
        self.storage = RolloutStorage(
            ppo.steps_per_env, env.n_envs, env.obs_size, env.action_size, self.device
        )
        self.generator = torch.Generator().manual_seed(config.seed)
        self.samples = 0
        self.updates = 0
        self.wall_s = 0.0
        self._load()

    @property
    def checkpoint_path(self) -> Path:
        return self.run_dir / "checkpoint.pt"

    def _modules(self) -> dict:
        return {"policy": self.policy, "normalizer": self.normalizer, "optimizer": self.ppo.optimizer}

    def _load(self) -> None:
        counters = load_checkpoint(self.checkpoint_path, self._modules(), self.generator, self.device)
        if counters is not None:
            self.samples, self.updates, self.wall_s = (
                counters["samples"],
                counters["updates"],
                counters["wall_s"],
            )
            self._log(f"resumed from {self.checkpoint_path} at {self.samples} samples, update {self.updates}")

    def save(self) -> None:
        counters = {"samples": self.samples, "updates": self.updates, "wall_s": self.wall_s}
        config = {"ppo": self.config.ppo.to_dict(), "total_samples": self.config.total_samples}
        save_checkpoint(self.checkpoint_path, self._modules(), counters, self.generator, config)

    def _log(self, text: str) -> None:
        if not self.quiet:
            print(text, file=sys.stderr, flush=True)

    def train(self) -> list[dict]:
        """Run updates until the sample budget; returns the metrics of this call's updates."""
        cfg, ppo = self.config, self.config.ppo
        env, storage = self.env, self.storage
        obs = torch.as_tensor(env.reset(), dtype=torch.float32, device=self.device)
        self.normalizer.update(obs)
        episode_return = torch.zeros(env.n_envs, device=self.device)
        history: list[dict] = []
        per_update = ppo.steps_per_env * env.n_envs
        while self.samples < cfg.total_samples:
            start = time.perf_counter()
            finished: list[float] = []
            reward_sum = 0.0
            with torch.no_grad():
                for _ in range(ppo.steps_per_env):
                    x = self.normalizer(obs)
                    dist = self.policy.distribution(x)
                    action = dist.sample()
                    result = env.step(action.cpu().numpy().astype(np.float64))
                    reward = torch.as_tensor(result.reward, dtype=torch.float32, device=self.device)
                    done = torch.as_tensor(result.done, dtype=torch.float32, device=self.device)
                    storage.add(x, action, dist.log_prob(action).sum(-1), self.policy.value(x), reward, done)
                    episode_return += reward
                    finished += episode_return[done > 0].tolist()
                    episode_return[done > 0] = 0.0
                    reward_sum += float(reward.sum())
                    obs = torch.as_tensor(result.obs, dtype=torch.float32, device=self.device)
                    self.normalizer.update(obs)
                storage.compute_returns(self.policy.value(self.normalizer(obs)), ppo.gamma, ppo.lam)
            losses = self.ppo.update(storage, self.generator)
            self.samples += per_update
            self.updates += 1
            self.wall_s += time.perf_counter() - start
            metrics = {
                "update": self.updates,
                "samples": self.samples,
                "wall_s": round(self.wall_s, 3),
                "reward_per_step": reward_sum / per_update,
                "episode_return": float(np.mean(finished)) if finished else None,
                "episodes": len(finished),
                **losses,
            }
            history.append(metrics)
            with open(self.run_dir / "metrics.jsonl", "a") as f:
                f.write(json.dumps(metrics) + "\n")
            if self.updates % cfg.log_every_updates == 0:
                rate = self.samples / max(self.wall_s, 1e-9)
                left = (cfg.total_samples - self.samples) / max(rate, 1e-9)
                self._log(
                    f"update {self.updates}: {self.samples} samples, reward/step {metrics['reward_per_step']:.4f}, "
                    f"{rate:.0f} samples/s, ~{left:.0f} s left"
                )
            if self.updates % cfg.checkpoint_every_updates == 0:
                self.save()
        self.save()
        return history
