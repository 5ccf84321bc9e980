"""The shot list: a player's directed shots (its own and "whoever's turn" ones) in order, then random play."""

from __future__ import annotations

from sim_backend.strategy.base import MatchContext, Shot, Situation
from sim_backend.strategy.random_play import RandomPlay


class ShotListPlay:
    """Listed shots first (from the match's shared queue), random play once the list has none for us."""

    def __init__(self, player: int, context: MatchContext) -> None:
        self.player = player
        self.shots = context.shots
        self.fallback = RandomPlay(player, context)

    def next_shot(self, situation: Situation) -> Shot:
        listed = self.shots.take(situation.player, situation.hit)
        return listed if listed is not None else self.fallback.next_shot(situation)

    def played(self) -> None:
        self.shots.played(self.player)

    def new_point(self) -> None:
        """The shared queue is renewed once per point by its owner (the match), not by each player."""
