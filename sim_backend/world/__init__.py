"""The simulated world: dimensions, the arena, the ball and its physics, paddles and the humanoid bodies."""
