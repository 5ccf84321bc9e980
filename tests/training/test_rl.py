"""The RL stack: GAE and the normaliser against hand computations; learning happens; runs resume."""

from __future__ import annotations

import json

import numpy as np
import torch

from training.commands.smoke import SMOKE_PPO
from training.rl.config import RunConfig
from training.rl.normalizer import RunningNormalizer
from training.rl.runner import OnPolicyRunner
from training.rl.storage import RolloutStorage
from training.tasks.reach import FloatingReach


def test_gae_matches_hand_computation():
    # One env, three steps, gamma 0.5, lambda 0.5; a done at step 1 cuts the bootstrap.
    s = RolloutStorage(3, 1, 1, 1, torch.device("cpu"))
    for r, v, d in ((1.0, 0.5, 0.0), (2.0, 1.0, 1.0), (0.0, 2.0, 0.0)):
        s.add(
            torch.zeros(1, 1),
            torch.zeros(1, 1),
            torch.zeros(1),
            torch.tensor([v]),
            torch.tensor([r]),
            torch.tensor([d]),
        )
    s.compute_returns(torch.tensor([4.0]), gamma=0.5, lam=0.5)
    # step 2: delta = 0 + 0.5*4 - 2 = 0 -> A2 = 0
    # step 1 (done): delta = 2 - 1 = 1 -> A1 = 1
    # step 0: delta = 1 + 0.5*1.0 - 0.5 = 1 -> A0 = 1 + 0.25*1 = 1.25
    assert torch.allclose(s.advantages[:, 0], torch.tensor([1.25, 1.0, 0.0]))
    assert torch.allclose(s.returns[:, 0], torch.tensor([1.75, 2.0, 2.0]))


def test_normalizer_matches_numpy_over_batches():
    rng = np.random.default_rng(0)
    data = rng.normal(3.0, 2.0, size=(1000, 4)) * np.array([1, 10, 0.1, 5])
    norm = RunningNormalizer(4, clip=100.0)
    for chunk in np.array_split(data, 7):
        norm.update(torch.as_tensor(chunk))
    assert np.allclose(norm.mean.numpy(), data.mean(0), rtol=1e-9)
    assert np.allclose(norm.var.numpy(), data.var(0), rtol=1e-6)
    x = torch.as_tensor(data[:5])
    assert np.allclose(norm(x).numpy(), (data[:5] - data.mean(0)) / np.sqrt(data.var(0) + 1e-8), atol=1e-6)


def test_ppo_learns_the_reach_task_and_resumes(tmp_path):
    """Learning happens: reward per step rises well above the untrained policy's (about 0.08 at the start)."""
    env = FloatingReach(32, seed=0)
    run = RunConfig(total_samples=20_480, checkpoint_every_updates=5, seed=0, ppo=SMOKE_PPO)
    history = OnPolicyRunner(env, run, tmp_path, quiet=True).train()
    first = np.mean([h["reward_per_step"] for h in history[:3]])
    # Resume: a new runner on the same directory continues from the checkpoint's sample count.
    longer = RunConfig(total_samples=40_960, checkpoint_every_updates=5, seed=0, ppo=SMOKE_PPO)
    runner = OnPolicyRunner(FloatingReach(32, seed=1), longer, tmp_path, quiet=True)
    assert runner.samples == 20_480
    more = runner.train()
    assert runner.samples == 40_960 and len(more) == 20
    last = np.mean([h["reward_per_step"] for h in more[-5:]])
    assert last > 2.0 * first, (first, last)
    lines = (tmp_path / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(x)["samples"] for x in lines] == [1024 * (i + 1) for i in range(40)]
