"""Random play: a uniform skill and a uniform target on the opponent's half; in cooperative play a target
short of the far end and, for a humanoid, the push on the side the ball comes to."""

from __future__ import annotations

from sim_backend.ballistics.flight import BallState
from sim_backend.ballistics.planner import side_sign
from sim_backend.skill.catalog import SKILLS
from sim_backend.strategy.base import MatchContext, Shot, Situation
from sim_backend.world.dimensions import TABLE

# Cooperative targets: depth from the net (m) and |y| (m), inside the far half with a margin.
COOPERATIVE_DEPTH_M = (0.55, 1.05)
COOPERATIVE_HALF_WIDTH_M = 0.35
COOPERATIVE_SKILLS = ("forehand_drive", "backhand_drive", "forehand_push")
# Competitive targets: from 0.45 m behind the net to 0.2 m short of the end line, 0.18 m inside the sides.
COMPETITIVE_MIN_DEPTH_M = 0.45
COMPETITIVE_END_MARGIN_M = 0.2
COMPETITIVE_SIDE_MARGIN_M = 0.18


class RandomPlay:
    """Every shot at random, from the match's random stream."""

    def __init__(self, player: int, context: MatchContext) -> None:
        self.player = player
        self.rng = context.rng

    def next_shot(self, situation: Situation) -> Shot:
        sign = -side_sign(situation.player)  # the opponent's half
        rng = self.rng
        if situation.cooperative:
            x, y = (
                rng.uniform(*COOPERATIVE_DEPTH_M),
                rng.uniform(-COOPERATIVE_HALF_WIDTH_M, COOPERATIVE_HALF_WIDTH_M),
            )
            skill = str(rng.choice(list(COOPERATIVE_SKILLS)))
            if situation.kind == "humanoid" and situation.ball is not None:
                skill = cooperative_push(situation.ball, situation.player, situation.handedness)
        else:
            x = rng.uniform(COMPETITIVE_MIN_DEPTH_M, TABLE.half_length_m - COMPETITIVE_END_MARGIN_M)
            half = TABLE.half_width_m - COMPETITIVE_SIDE_MARGIN_M
            y = rng.uniform(-half, half)
            skill = str(rng.choice(SKILLS))
        return Shot(skill, (sign * x, y), situation.player)

    def played(self) -> None:
        """Nothing to remember."""

    def new_point(self) -> None:
        """Nothing to remember."""


def cooperative_push(ball: BallState, player: int, handedness: str) -> str:
    """A humanoid's skill for keeping a rally going: the push on the side the ball comes to.

    Pushes are the strokes the tracked humanoid returns best (drill, 300 balls per commanded skill:
    forehand push 45 good returns, backhand push 20, backhand drive 7, forehand drive 5, smash 3;
    docs/training_runs.md, "Fourth session"). The side is where the ball's straight-line course crosses the
    player's end line, seen from the player."""
    end_x = side_sign(player) * TABLE.half_length_m
    vx = ball.vel[0]
    t = (end_x - ball.pos[0]) / vx if abs(vx) > 1e-6 else 0.0
    y = ball.pos[1] + ball.vel[1] * max(t, 0.0)
    right = -y if side_sign(player) < 0 else y  # the player at -x faces +x: its right is -y
    forehand = right > 0.0 if handedness == "right" else right < 0.0
    return "forehand_push" if forehand else "backhand_push"
