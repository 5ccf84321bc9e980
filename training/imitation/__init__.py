"""Latent-conditioned imitation: style features, the learner, skill fine-tuning."""
