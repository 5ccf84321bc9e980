"""Play points between a learner and an opponent and label every shot the learner chose.

A point is played by `simulate` (the product's own match loop, the players' limits and the referee); the
learner's strategy is wrapped in a `Recorder` that keeps each decision's observation and action and whether
the shot was struck. After the play the recording's events say how each point ended and which of the
learner's shots the opponent returned. Games run in worker processes, one seed each.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from sim_backend.match.loop import simulate
from sim_backend.settings import MatchSettings, PlayerSpec
from sim_backend.skill.catalog import SKILLS
from sim_backend.strategy.base import MatchContext, Shot, ShotListQueue, Situation
from sim_backend.strategy.cvae import CvaePlay, encode_action
from sim_backend.strategy.decisions import Decision, Recorder
from sim_backend.strategy.observation import OBS_DIM, target_to_own, target_to_world
from sim_backend.strategy.registry import build_strategy

EXPLORE = "explore"  # iteration 0: uniform skill, uniform target over the whole far half
# The scripted stand-in for a person (issue 17, Table 5; docs/results/person.md): the analytic planner's
# floating paddle with a club player's limits (its reaction time 0.24 s, reach 0.8 m, footwork and racket
# speed: sim_backend/players/limits.py, sources there) and its aim noise (face 0.03 rad, speed 2 %), choosing
# its shots as people do (the human-like strategy, from match statistics: sim_backend/strategy/human_like.py).
STAND_IN = "person-stand-in"
EXPLORE_X = (0.05, 1.35)
EXPLORE_Y = 0.74


class ExplorePlay:
    """Random actions over the whole action space (Algorithm 1's iteration 0)."""

    def __init__(self, player: int, rng: np.random.Generator) -> None:
        self.player, self.rng = player, rng

    def next_shot(self, situation: Situation) -> Shot:
        skill = str(self.rng.choice(SKILLS))
        x = self.rng.uniform(*EXPLORE_X)
        y = self.rng.uniform(-EXPLORE_Y, EXPLORE_Y)
        return Shot(skill, target_to_world(situation.player, (x, y)), situation.player)

    def played(self) -> None:
        pass

    def new_point(self) -> None:
        pass


@dataclass(frozen=True)
class Matchup:
    """Who plays: the learner's strategy (EXPLORE, a bundle path or a strategy name) against the opponent's
    (a strategy name or bundle path), both players floating with human limits (or humanoids)."""

    learner: str
    opponent: str
    goal: str  # "competitive" or "cooperative"
    players: str = "floating"
    temperature: float = 1.0
    points_per_game: int = 40
    max_rally_s: float = 60.0


@dataclass
class GameResult:
    obs: np.ndarray  # (n, 33) the learner's decisions that were struck
    actions: np.ndarray  # (n, 7)
    skills: list[str]
    good: np.ndarray  # (n,) bool: kept as a demonstration (won point / returned by the opponent)
    landed: list  # (n,) where the struck ball first bounced on the far side, own frame (None: not there)
    points: list[dict] = field(default_factory=list)  # per point: winner (learner-relative), returns, reason
    point_of: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # (n,) the decision's point
    returned: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # (n,) the opponent hit it back
    draws: list = field(default_factory=list)  # (n,) an RL policy's draws (None for other learners)
    from_end: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # (n,) learner's shots after it


def _spec(players: str, strategy: str) -> PlayerSpec:
    if strategy == STAND_IN:  # a person's stand-in is a floating paddle whoever the agent is
        return PlayerSpec(kind="floating", strategy="human-like", limits="human")
    if players == "floating":
        return PlayerSpec(kind="floating", strategy=strategy, limits="human")
    return PlayerSpec(kind="humanoid", controller="wbc", strategy=strategy)


def play_game(matchup: Matchup, seed: int) -> GameResult:
    """One game (or `points_per_game` rallies) with the learner on side seed % 2."""
    side = seed % 2
    rng = np.random.default_rng(seed + 7_919)
    context = MatchContext(ShotListQueue(()), rng)
    if matchup.learner == EXPLORE:
        inner = ExplorePlay(side, rng)
    elif matchup.learner.endswith(".npz"):
        from sim_backend.strategy.cvae import Style

        inner = CvaePlay(side, context, Path(matchup.learner), Style(temperature=matchup.temperature))
    else:
        inner = build_strategy(matchup.learner, side, context)
    recorder = Recorder(inner)
    names = ["random", "random"]
    names[1 - side] = matchup.opponent
    specs = tuple(_spec(matchup.players, n) for n in names)
    cooperative = matchup.goal == "cooperative"
    settings = MatchSettings(
        mode="rally" if cooperative else "match",
        points=matchup.points_per_game,
        n_games=1,
        seed=seed,
        players=specs,
        first_server=int(rng.integers(2)),
        between_points_s=0.0,
        max_rally_s=matchup.max_rally_s,
    )
    rec = simulate(settings, strategies={side: recorder}, frames=False)
    return label(rec.events, recorder.decisions, side, cooperative)


def _points(events: list[dict]) -> list[list[dict]]:
    """The events split per point (each point ends at a point, let or void event)."""
    out, cur = [], []
    for e in events:
        cur.append(e)
        if e["kind"] in ("point", "let", "void"):
            out.append(cur)
            cur = []
    return out


def label(events: list[dict], decisions: list[Decision], side: int, cooperative: bool) -> GameResult:
    """Which struck decisions are demonstrations, from the play's events (module docstring)."""
    per_point = _points(events)
    by_point: dict[int, list[Decision]] = {}
    for d in decisions:
        if d.struck:
            by_point.setdefault(d.point, []).append(d)
    obs, actions, skills, good, landed, summary = [], [], [], [], [], []
    point_of, returned_of, draws, from_end = [], [], [], []
    for k, evs in enumerate(per_point):
        end = evs[-1]
        hits = [e for e in evs if e["kind"] == "hit"]
        # Legal returns after the serve: a hit whose ball next bounced on the far side before another hit.
        hit_idx = [i for i, e in enumerate(evs) if e["kind"] == "hit"]
        serve_hit = hit_idx[0] if hit_idx and evs[0]["kind"] == "serve" else None
        returns = opponent_returns = 0
        learner_hits = []  # (event index, where it bounced on the far side or None), serve left out
        for i in hit_idx:
            e = evs[i]
            after = [
                f for f in evs[i + 1 :] if f["kind"] in ("hit", "bounce", "floor", "point", "let", "void")
            ]
            nxt = after[0] if after else None
            on_far = nxt is not None and nxt["kind"] == "bounce" and nxt["side"] == 1 - e["player"]
            if i == serve_hit:
                continue
            returns += int(on_far)
            opponent_returns += int(on_far and e["player"] != side)
            if e["player"] == side:
                learner_hits.append((i, nxt["pos"] if on_far else None))
        if end["kind"] == "point":
            won = end["winner"] == side
        else:
            won = None
        summary.append({"won": won, "returns": returns, "opponent_returns": opponent_returns,
                        "reason": end.get("reason", end["kind"]), "hits": len(hits)})  # fmt: skip
        if end["kind"] != "point" and not cooperative:
            continue  # a let or a voided point teaches nothing about winning
        mine = by_point.get(k, [])
        n_mine = min(len(mine), len(learner_hits))
        # The serve is not a strategy decision: the recorder's struck decisions match the learner's returns.
        for j, (d, (i, land)) in enumerate(zip(mine, learner_hits, strict=False)):
            returned = any(f["kind"] == "hit" and f["player"] != side for f in evs[i + 1 :])
            keep = returned if cooperative else bool(won)
            obs.append(d.obs)
            actions.append(encode_action(d.skill, d.target_own))
            skills.append(d.skill)
            good.append(keep)
            landed.append(None if land is None else target_to_own(side, (land[0], land[1])))
            point_of.append(k)
            returned_of.append(returned)
            draws.append(d.draw)
            from_end.append(n_mine - 1 - j)
    return GameResult(
        np.asarray(obs, float).reshape(-1, OBS_DIM),
        np.asarray(actions, float).reshape(-1, 7),
        skills,
        np.asarray(good, bool),
        landed,
        summary,
        np.asarray(point_of, int),
        np.asarray(returned_of, bool),
        draws,
        np.asarray(from_end, int),
    )


def _play(args: tuple[Matchup, int]) -> GameResult:
    return play_game(*args)


def collect(matchup: Matchup, seeds: list[int], jobs: int = 2) -> list[GameResult]:
    """Play one game per seed (in `jobs` processes) and return their labelled decisions."""
    work = [(matchup, s) for s in seeds]
    if jobs <= 1:
        return [_play(w) for w in work]
    with get_context("spawn").Pool(jobs) as pool:
        return pool.map(_play, work, chunksize=1)


def play_points(
    matchup: Matchup, points: int, first_seed: int, jobs: int = 2
) -> tuple[list[GameResult], list[int]]:
    """Play games with seeds first_seed, first_seed + 1, ... until at least `points` points (rallies) are
    played, in batches sized from the points per game seen so far; the games and their seeds."""
    first_guess = matchup.points_per_game if matchup.goal == "cooperative" else 18  # points per game
    results: list[GameResult] = []
    seeds: list[int] = []
    while (have := sum(len(r.points) for r in results)) < points:
        per_game = max(1, int(np.mean([len(r.points) for r in results]))) if results else first_guess
        batch = [first_seed + len(seeds) + j for j in range(max(jobs, -(-(points - have) // per_game)))]
        seeds += batch
        results += collect(matchup, batch, jobs)
    return results, seeds


def summarize(results: list[GameResult], cooperative: bool) -> dict:
    """Win rate (competitive) or average legal returns per rally (cooperative) and counts."""
    points = [p for r in results for p in r.points]
    decided = [p for p in points if p["won"] is not None]
    wins = sum(1 for p in decided if p["won"])
    n = len(decided)
    win_rate = wins / n if n else math.nan
    rounds = float(np.mean([p["returns"] for p in points])) if points else math.nan
    return {
        "points": len(points),
        "decided": n,
        "win_rate": win_rate,
        "win_rate_se": math.sqrt(win_rate * (1 - win_rate) / n) if n else math.nan,
        "rally_rounds": rounds,
        # The opponent's legal returns per point (rally): a person's "average hits" in Table 5.
        "opponent_returns": float(np.mean([p["opponent_returns"] for p in points])) if points else math.nan,
        "shots": int(sum(len(r.skills) for r in results)),
        "kept": int(sum(int(r.good.sum()) for r in results)),
    }
