"""Every strategy by name: its label and description (the add-on's menu) and how to build it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from sim_backend.strategy.base import MatchContext, Strategy
from sim_backend.strategy.random_play import RandomPlay
from sim_backend.strategy.shot_list import ShotListPlay


@dataclass(frozen=True)
class StrategyInfo:
    name: str
    label: str
    description: str
    build: Callable[[int, MatchContext], Strategy]


STRATEGIES: dict[str, StrategyInfo] = {
    info.name: info
    for info in (
        StrategyInfo(
            "shots",
            "Shot list",
            "Play this player's directed shots in order, then choose targets at random",
            ShotListPlay,
        ),
        StrategyInfo(
            "random",
            "Random",
            "Aim every return at a random point of the opponent's half (the shot list is ignored)",
            RandomPlay,
        ),
    )
}
DEFAULT_STRATEGY = "shots"


def check_strategy(name: str) -> str:
    """The name if a strategy of that name exists; a ValueError naming the known ones otherwise."""
    if name not in STRATEGIES:
        raise ValueError(f"unknown strategy {name!r}; known: {', '.join(STRATEGIES)}")
    return name


def build_strategy(name: str, player: int, context: MatchContext) -> Strategy:
    """The strategy `name` for `player` in a match."""
    return STRATEGIES[check_strategy(name)].build(player, context)
