"""Batched environments over MuJoCo's threaded batch stepping: a drill (launched balls) and a match."""

from sim_backend.envs.arena_sim import SideSpec
from sim_backend.envs.base import StepResult, VecEnv
from sim_backend.envs.drill import DrillConfig, DrillEnv
from sim_backend.envs.match_env import MatchEnv, MatchEnvConfig

__all__ = ["DrillConfig", "DrillEnv", "MatchEnv", "MatchEnvConfig", "SideSpec", "StepResult", "VecEnv"]
