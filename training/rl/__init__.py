"""On-policy RL in the manner of rsl_rl: modules, storage, PPO, a runner with checkpoints."""
