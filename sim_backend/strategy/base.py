"""What a strategy is: given the situation when the ball starts toward a player, that player's next shot."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from sim_backend.ballistics.flight import BallState
from sim_backend.ballistics.planner import SPINS
from sim_backend.skill.catalog import check_skill
from sim_backend.world.dimensions import TABLE


class ShotError(ValueError):
    """An invalid shot; the message names the field."""


# A directed shot's speed: "" the stroke's own; a floating paddle plays the fastest flight of the stroke's
# range that clears the net ("fast", the default) or one from the slower part of it ("medium": from 35 %
# of the range on, "slow": from 70 %); a humanoid on the whole-body controller swings at the paces of
# SPEED_PACES.
SPEED_CLASSES = ("", "slow", "medium", "fast")
SPEED_FLIGHT_FROM = {"medium": 0.35, "slow": 0.7}
MAX_ARC_M = 1.0


@dataclass(frozen=True)
class Shot:
    """One directed shot: which player plays it (None: whoever's turn), the skill and the landing target; its
    speed class (SPEED_CLASSES) and arc: the ball at least `arc_m` over the net (0: the planner's own
    margin; floating players); `hit`: the rally's hit it is played at (the serve is hit 1, so 2 is the
    return of serve; None: the player's next stroke, in the list's order)."""

    skill: str
    target_xy: tuple[float, float]
    player: int | None = None
    speed: str = ""
    arc_m: float = 0.0
    hit: int | None = None
    spin: str = (
        ""  # "top", "back", "side" (the racket brushes the ball: sim_backend.ballistics.planner; floating)
    )

    def flight_time_range(self, range_s: tuple[float, float]) -> tuple[float, float]:
        """The part of a stroke's flight-time range its speed class plays."""
        lo, hi = range_s
        return (lo + SPEED_FLIGHT_FROM.get(self.speed, 0.0) * (hi - lo), hi)

    def problem(self, where: str) -> str | None:
        """What is wrong with this shot (the message names `where`'s field), or None."""
        try:
            check_skill(self.skill)
        except ValueError as e:
            return f"{where}.skill: {e}"
        if self.player not in (None, 0, 1):
            return f"{where}.player must be 0, 1 or null, got {self.player!r}"
        if self.hit is not None and (
            isinstance(self.hit, bool) or not isinstance(self.hit, int) or self.hit < 2
        ):
            return f"{where}.hit must be a rally's hit number from 2 (the return of serve; the serve is 1), got {self.hit!r}"
        if self.spin not in SPINS:
            return f"{where}.spin: unknown spin {self.spin!r}; known: top, back, side (or none)"
        if self.speed not in SPEED_CLASSES:
            return f"{where}.speed: unknown speed {self.speed!r}; known: slow, medium, fast (or none)"
        if not (
            isinstance(self.arc_m, int | float)
            and math.isfinite(self.arc_m)
            and 0.0 <= self.arc_m <= MAX_ARC_M
        ):
            return f"{where}.arc_m must be between 0 and {MAX_ARC_M} m over the net, got {self.arc_m!r}"
        x, y = self.target_xy
        if not (math.isfinite(x) and math.isfinite(y)):
            return f"{where}.target must be finite, got {list(self.target_xy)}"
        if not (abs(x) <= TABLE.half_length_m and abs(y) <= TABLE.half_width_m) or abs(x) < 0.05:
            return (
                f"{where}.target {list(self.target_xy)} is off the table: |x| must be in [0.05, "
                f"{TABLE.half_length_m}] and |y| at most {TABLE.half_width_m} m"
            )
        if self.player is not None and (x < 0) == (self.player == 0):
            return f"{where}.target {list(self.target_xy)} is on player {self.player}'s own half"
        return None


@dataclass(frozen=True)
class Situation:
    """What a strategy sees when the ball starts toward `player`: the ball as it comes (None before a
    serve's toss), who plays (`kind` "floating" or "humanoid", and `handedness`), whether the rally
    is played to keep it going (cooperative) or to win the point, and the observation o = (s, s~, b) of
    sim_backend.strategy.observation (None where the caller has no players to observe)."""

    player: int
    ball: BallState | None
    kind: str
    handedness: str
    cooperative: bool
    observation: np.ndarray | None = None
    hit: int | None = None  # the rally's hit this shot will be (the serve is 1; None: not counted)


class Strategy(Protocol):
    """A player's shot chooser. `next_shot` is asked once per incoming ball; `played` says the shot it
    returned was struck; `new_point` that a point is over (a shot handed out but never struck may be
    offered again)."""

    def next_shot(self, situation: Situation) -> Shot: ...
    def played(self) -> None: ...
    def new_point(self) -> None: ...


@dataclass
class MatchContext:
    """What a strategy may be built from: the match's directed shots (one `ShotList` for both players),
    its random stream (shared with the match loop, so that a strategy's draws keep their place in it)."""

    shots: ShotListQueue
    rng: np.random.Generator


class ShotListQueue:
    """A match's directed shots in order, shared by both players: each shot goes to its player (or to
    whoever's turn it is), once; a shot handed out but never struck goes back in line for the next point."""

    def __init__(self, shots: tuple[Shot, ...]) -> None:
        self.queue = list(enumerate(shots))  # (place in the list, shot) not yet played
        self.unplayed: dict[int, tuple[int, Shot]] = {}  # handed out, not yet struck, by player

    def take(self, player: int, hit: int | None = None) -> Shot | None:
        """The next listed shot for `player` at the rally's hit number `hit`, its target on the opponent's half
        (None when none is left): the first in the list's order that is this player's (or whoever's) and has no
        hit number or this one; a shot numbered for another hit waits for it."""
        for i, (place, shot) in enumerate(self.queue):
            if shot.hit is not None and shot.hit != hit:
                continue
            if shot.player in (None, player):
                target = shot.target_xy
                if shot.player is None and (target[0] < 0) == (player == 0):
                    target = (-target[0], -target[1])  # "whoever's turn": mirror onto the opponent's half
                del self.queue[i]
                self.unplayed[player] = (place, shot)
                return replace(shot, target_xy=target, player=player)
        return None

    def handed(self, player: int) -> int | None:
        """The list place of the shot handed to `player` and not yet struck (None: none is)."""
        return self.unplayed[player][0] if player in self.unplayed else None

    def played(self, player: int) -> None:
        self.unplayed.pop(player, None)

    def new_point(self) -> None:
        self.queue = sorted([*self.unplayed.values(), *self.queue], key=lambda item: item[0])
        self.unplayed.clear()
