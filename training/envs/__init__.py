"""Batched environments over MuJoCo's threaded batch stepping: a drill (launched balls) and a match."""

from training.envs.arena_sim import SideSpec
from training.envs.base import StepResult, VecEnv
from training.envs.drill import DrillConfig, DrillEnv
from training.envs.match_env import MatchEnv, MatchEnvConfig

__all__ = ["DrillConfig", "DrillEnv", "MatchEnv", "MatchEnvConfig", "SideSpec", "StepResult", "VecEnv"]
