"""`python -m training smoke`: PPO on the floating-reach task, exported as a test bundle; shows that
learning happens."""

from __future__ import annotations

from pathlib import Path

from training.export import export_actor
from training.provenance import git_commit, launch_command
from training.rl.config import PPOConfig, RunConfig
from training.rl.runner import OnPolicyRunner
from training.tasks.reach import ACTION_SPEC, OBS_SPEC, FloatingReach

SMOKE_PPO = PPOConfig(
    hidden_sizes=(64, 64), action_std=0.3, learning_rate=1e-3, minibatch_size=512, steps_per_env=32
)


def smoke(samples: int, out: Path, n_envs: int = 32, seed: int = 0, quiet: bool = False) -> dict:
    """Train, export the bundle, and return first/last reward per step."""
    env = FloatingReach(n_envs, seed=seed)
    config = RunConfig(total_samples=samples, checkpoint_every_updates=10, seed=seed, ppo=SMOKE_PPO)
    runner = OnPolicyRunner(env, config, out, quiet=quiet)
    history = runner.train()
    manifest = {
        "name": "floating_reach_smoke",
        "kind": "test",
        "skill": None,
        "control_hz": 30.0,
        "provenance": {
            "command": launch_command(),
            "config": runner.config.ppo.to_dict(),
            "commit": git_commit(),
            "samples": runner.samples,
            "wall_clock_s": runner.wall_s,
        },
    }
    export_actor(
        out / "floating_reach_smoke.npz", runner.policy, runner.normalizer, OBS_SPEC, ACTION_SPEC, manifest
    )
    rewards = [h["reward_per_step"] for h in history]
    return {
        "first": rewards[0] if rewards else None,
        "last": rewards[-1] if rewards else None,
        "updates": len(history),
    }
