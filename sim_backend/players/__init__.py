"""Players as the match sees them: the floating paddle, the humanoid runtime, and their construction."""
