"""Headless table-tennis simulation: MuJoCo scenes, ball physics, rules, environments, recordings."""

__version__ = "0.1.0"
