"""The strategy seam: the registry, the shot list's shared queue, random play's targets, per-player choice."""

from __future__ import annotations

import numpy as np
import pytest

from sim_backend.ballistics.flight import BallState
from sim_backend.match.loop import simulate
from sim_backend.settings import MatchSettings, PlayerSpec, SettingsError, Shot
from sim_backend.skill.catalog import SKILLS
from sim_backend.strategy.base import MatchContext, ShotListQueue, Situation
from sim_backend.strategy.registry import STRATEGIES, build_strategy

HALF_LENGTH_M, HALF_WIDTH_M = 2.74 / 2, 1.525 / 2  # ITTF table
TO_P0 = BallState(0.0, (1.0, 0.0, 1.0), (-6.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def _situation(player: int, cooperative: bool, kind: str = "floating") -> Situation:
    return Situation(player, TO_P0, kind, "right", cooperative)


def test_the_registry_names_the_shot_list_and_random_play_and_settings_refuse_others() -> None:
    assert list(STRATEGIES) == ["shots", "random", "human-like", "competitive", "cooperative"]
    assert all(info.label and info.description for info in STRATEGIES.values())
    assert PlayerSpec().strategy == "shots"
    with pytest.raises(
        SettingsError,
        match=r"players\[1\].strategy: unknown strategy 'chess'; known: shots, random, human-like, competitive",
    ):
        MatchSettings(players=(PlayerSpec(), PlayerSpec(strategy="chess")))


def test_the_shot_queue_hands_out_each_shot_once_and_requeues_unstruck_ones_in_order() -> None:
    mine = Shot("forehand_drive", (1.0, 0.3), 0)
    theirs = Shot("backhand_push", (-0.8, -0.2), 1)
    anyone = Shot("forehand_push", (0.9, 0.1), None)  # written on player 1's half
    queue = ShotListQueue((mine, theirs, anyone))
    assert queue.take(1) == Shot("backhand_push", (-0.8, -0.2), 1)
    # Player 1 again: the "whoever" shot, mirrored onto player 0's half (x < 0).
    assert queue.take(1) == Shot("forehand_push", (-0.9, -0.1), 1)
    assert queue.take(0) == Shot("forehand_drive", (1.0, 0.3), 0)
    assert queue.take(0) is None and queue.take(1) is None
    queue.played(0)  # player 0 struck its shot; player 1's last one never was
    queue.new_point()
    # Back in line, still anyone's: now player 0's turn, aimed at player 1's half as written.
    assert queue.take(0) == Shot("forehand_push", (0.9, 0.1), 0)
    assert queue.take(1) is None


def test_a_shot_numbered_for_a_rally_hit_waits_for_that_hit() -> None:
    at_four = Shot("backhand_push", (0.6, -0.2), 0, hit=4)
    next_one = Shot("forehand_drive", (1.0, 0.3), 0)
    anyone_at_three = Shot("forehand_push", (0.9, 0.1), None, hit=3)
    queue = ShotListQueue((at_four, next_one, anyone_at_three))
    # Hit 2 (player 0 returns the serve): the numbered shot waits, the next unnumbered one is played.
    assert queue.take(0, 2) == Shot("forehand_drive", (1.0, 0.3), 0)
    queue.played(0)
    # Hit 3 is player 1's: the "whoever" shot numbered 3, mirrored onto player 0's half.
    assert queue.take(1, 3) == Shot("forehand_push", (-0.9, -0.1), 1, hit=3)
    queue.played(1)
    assert queue.take(0, 5) is None  # hit 5: nothing numbered 5, nothing unnumbered left
    assert queue.take(0, 4) == at_four
    assert Shot("forehand_drive", (1.0, 0.3), 0, hit=1).problem("shot").startswith("shot.hit")
    assert Shot("forehand_drive", (1.0, 0.3), 0, hit=2).problem("shot") is None


@pytest.mark.parametrize("player", [0, 1])
def test_random_play_aims_inside_the_opponents_half(player: int) -> None:
    strategy = build_strategy("random", player, MatchContext(ShotListQueue(()), np.random.default_rng(3)))
    far = 1.0 if player == 0 else -1.0
    competitive = [strategy.next_shot(_situation(player, False)) for _ in range(400)]
    xs = np.array([s.target_xy[0] for s in competitive]) * far
    ys = np.array([s.target_xy[1] for s in competitive])
    # 0.45 m behind the net to 0.2 m short of the end line, 0.18 m inside the sidelines.
    assert xs.min() >= 0.45 and xs.max() <= HALF_LENGTH_M - 0.2
    assert np.abs(ys).max() <= HALF_WIDTH_M - 0.18
    assert {s.skill for s in competitive} == set(SKILLS)
    cooperative = [strategy.next_shot(_situation(player, True)) for _ in range(200)]
    xs = np.array([s.target_xy[0] for s in cooperative]) * far
    assert xs.min() >= 0.55 and xs.max() <= 1.05
    assert {s.skill for s in cooperative} == {"forehand_drive", "backhand_drive", "forehand_push"}


def test_a_random_player_ignores_the_list_while_a_shot_list_player_plays_it() -> None:
    target = (0.95, 0.35)
    shots = (Shot("backhand_drive", target, 0),)
    for strategy, listed_hits in (("shots", 1), ("random", 0)):
        players = (PlayerSpec(strategy=strategy, normal_noise_rad=0.0, speed_noise=0.0), PlayerSpec())
        rec = simulate(MatchSettings(mode="match", points=2, seed=4, shots=shots, players=players))
        hits = [e for e in rec.events if e["kind"] == "hit" and e["player"] == 0]
        assert hits, "player 0 never struck the ball"
        assert sum(e["target"] == list(target) for e in hits) == listed_hits, strategy
