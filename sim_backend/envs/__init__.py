"""Batched environments over MuJoCo's threaded batch stepping: a drill (launched balls) and a match."""
