"""Ball control, learned: a residual on top of the analytic stroke choice, trained by PPO in the drill
(config and reward, the learner, the bundle export)."""
