"""The referee: turns ball contacts into rules events, judges them, and keeps the score.

One Referee per env. The physics reports contacts (sim_backend.world.ball_world.BallContacts); the referee
feeds them to a rules.Rally, writes the recording's event dicts, and awards points on a MatchScore.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim_backend.ballistics.flight import Aero, BallState, predict
from sim_backend.match.rules import MatchScore, OutcomeKind, Rally, RallyOutcome
from sim_backend.world.ball_world import SURFACE_FLOOR, SURFACE_NET, SURFACE_TABLE
from sim_backend.world.physics import BallPhysics

OUT_OF_AREA_M = (7.0, 3.5)  # half-extents of the playing area beyond which the ball has left play
MAX_BALL_SPEED_MPS = 80.0


@dataclass
class Referee:
    """Rules, score and event log of one env."""

    physics: BallPhysics
    score: MatchScore
    events: list[dict[str, Any]] = field(default_factory=list)
    rally: Rally | None = None
    outcome: RallyOutcome | None = None

    def __post_init__(self) -> None:
        self.aero = Aero.from_physics(self.physics)
        self._bounced_since_hit: set[int] = set()

    @property
    def in_play(self) -> bool:
        return self.rally is not None and self.outcome is None

    def serve(self, t_s: float) -> int:
        """Start a point: the server tosses. Returns the server."""
        server = self.score.server
        assert server is not None, "match is over"
        self.rally = Rally(server)
        self.outcome = None
        self._bounced_since_hit: set[int] = set()
        self.rally.toss(t_s)
        self.events.append({"t": t_s, "kind": "serve", "player": server})
        return server

    def contact(
        self,
        surface: int,
        t_s: float,
        pos: np.ndarray,
        vel_in: np.ndarray,
        vel_out: np.ndarray,
        spin_in: np.ndarray,
        target: tuple[float, float] | None = None,
        skill: str | None = None,
        detail: dict | None = None,
    ) -> RallyOutcome | None:
        """Log and judge one contact (surface codes as in ball_world: 3 + k is player k's paddle); a paddle
        contact's event carries `detail` too (the shot list's place, the skill played and why)."""
        if self.events and t_s < self.events[-1]["t"]:
            # A contact found only in the block after the one at whose end an event was logged (a void,
            # the ball leaving the area) is dated back up to a substep, maybe before it: keep time order.
            t_s = float(self.events[-1]["t"])
        p = tuple(float(x) for x in pos)
        if surface == SURFACE_TABLE:
            side = 0 if p[0] < 0 else 1
            self.events.append({"t": t_s, "kind": "bounce", "side": side, "pos": list(p)})
            self._bounced_since_hit.add(side)
            return self._judge(self.rally.bounce(side, t_s, p) if self.in_play else None)
        if surface == SURFACE_NET:
            self.events.append({"t": t_s, "kind": "net", "pos": list(p)})
            return self._judge(self.rally.net(t_s) if self.in_play else None)
        if surface == SURFACE_FLOOR:
            return self.left_play(t_s, pos)
        player = surface - 3
        self.events.append(
            {
                "t": t_s,
                "kind": "hit",
                "player": player,
                "pos": list(p),
                "vel_in": [float(v) for v in vel_in],
                "vel_out": [float(v) for v in vel_out],
                "target": None if target is None else [float(target[0]), float(target[1])],
                "skill": skill,
                **(detail or {}),
            }
        )
        if not self.in_play:
            return None
        # Only a ball that has not yet bounced on the hitter's side can be a volley: predict just then.
        would_land = None
        if player not in self._bounced_since_hit:
            would_land = self._would_land_on(player, BallState(t_s, p, tuple(vel_in), tuple(spin_in)))
        self._bounced_since_hit = set()
        return self._judge(self.rally.hit(player, t_s, p, would_land_on_court=would_land))

    def left_play(self, t_s: float, pos: np.ndarray) -> RallyOutcome | None:
        """The ball touched the floor or left the playing area."""
        self.events.append({"t": t_s, "kind": "floor", "pos": [float(x) for x in pos]})
        return self._judge(self.rally.floor(t_s) if self.in_play else None)

    def void(self, reason: str, t_s: float) -> RallyOutcome | None:
        """The physics diverged or the rally stalled: replay the point."""
        if not self.in_play:
            return None
        return self._judge(self.rally.void(reason, t_s))

    def _would_land_on(self, player: int, incoming: BallState) -> bool:
        pred = predict(incoming, self.physics, duration_s=1.5, max_bounces=1, aero=self.aero)
        return bool(pred.bounces) and pred.bounces[0].side == player

    def _judge(self, outcome: RallyOutcome | None) -> RallyOutcome | None:
        if outcome is None or self.outcome is not None:
            return None
        self.outcome = outcome
        t = outcome.t_s
        if outcome.kind == OutcomeKind.LET:
            self.events.append({"t": t, "kind": "let"})
        elif outcome.kind == OutcomeKind.VOID:
            self.events.append({"t": t, "kind": "void", "reason": str(outcome.reason)})
        else:
            if outcome.fault_by is not None:
                self.events.append(
                    {"t": t, "kind": "fault", "player": outcome.fault_by, "reason": str(outcome.reason)}
                )
            update = self.score.apply(outcome)
            assert update is not None
            self.events.append(
                {
                    "t": t,
                    "kind": "point",
                    "winner": outcome.winner,
                    "score": list(update.points),
                    "games": list(update.games),
                    "reason": str(outcome.reason),
                }
            )
        return outcome


def out_of_area(pos: np.ndarray) -> np.ndarray:
    """Which balls (n, 3) have left the playing area (beyond the floor's extent or below it)."""
    return (np.abs(pos[:, 0]) > OUT_OF_AREA_M[0]) | (np.abs(pos[:, 1]) > OUT_OF_AREA_M[1]) | (pos[:, 2] < 0.0)


def diverged(pos: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """Which balls hold NaN/inf or an impossible speed (NaN compares False, hence the negations)."""
    speed2 = np.einsum("ni,ni->n", vel, vel)
    finite_pos = np.abs(pos).max(axis=1) < 1e6
    return ~(speed2 <= MAX_BALL_SPEED_MPS**2) | ~finite_pos
