"""The decisions a strategy made in a match, kept for learning from the play (training/strategy).

`Recorder` wraps a strategy and keeps each decision's observation and action and whether the shot was
struck; training labels them from the recording's events (training/strategy/collect.py `label`). A match
played against a person keeps its agent's decisions in the recording's meta (`to_meta`, `from_meta`), so
that recorded person play can fine-tune the agent (`python -m training strategy-from-plays`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_backend.strategy.base import Shot, Situation
from sim_backend.strategy.observation import target_to_own


@dataclass
class Decision:
    point: int  # the point's number in its game (0-based)
    t: float
    obs: np.ndarray
    skill: str
    target_own: tuple[float, float]
    struck: bool = False
    draw: dict | None = None  # what an RL policy drew (for its probability ratios)


class Recorder:
    """Wraps a strategy and keeps every decision."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.decisions: list[Decision] = []
        self.point = -1

    def next_shot(self, situation: Situation) -> Shot:
        shot = self.inner.next_shot(situation)
        t = situation.ball.t_s if situation.ball is not None else 0.0
        self.decisions.append(
            Decision(self.point, t, situation.observation.copy(), shot.skill,
                     target_to_own(situation.player, shot.target_xy), draw=getattr(self.inner, "last_draw", None))
        )  # fmt: skip
        return shot

    def played(self) -> None:
        """The player struck the ball: its decision in this point (a serve is struck without one)."""
        if self.decisions and self.decisions[-1].point == self.point:
            self.decisions[-1].struck = True
        self.inner.played()

    def new_point(self) -> None:
        self.point += 1
        self.inner.new_point()


def to_meta(decisions: list[Decision]) -> list[dict]:
    """Decisions as JSON-able rows (for a recording's meta)."""
    return [{"point": d.point, "t": float(d.t), "obs": [float(x) for x in d.obs], "skill": d.skill,
             "target_own": [float(d.target_own[0]), float(d.target_own[1])], "struck": bool(d.struck)}
            for d in decisions]  # fmt: skip


def from_meta(rows: list[dict]) -> list[Decision]:
    """The decisions `to_meta` wrote."""
    return [Decision(int(r["point"]), float(r["t"]), np.asarray(r["obs"], float), str(r["skill"]),
                     (float(r["target_own"][0]), float(r["target_own"][1])), bool(r["struck"])) for r in rows]  # fmt: skip
