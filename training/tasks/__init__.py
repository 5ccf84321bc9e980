"""Training tasks: wrappers that give an env the action space and reward a learner needs."""
