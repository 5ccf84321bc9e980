"""Training environments built on sim_backend's batched stepping."""
