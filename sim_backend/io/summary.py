"""Match statistics computed from a recording's events alone (for the CLI `info` command)."""

from __future__ import annotations

import math
import statistics
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

from sim_backend.io.recording import Recording

# Events that end a rally: hits after one of them belong to the next rally.
_RALLY_ENDS = ("point", "let", "void")


def _landing(events: Sequence[Mapping[str, Any]], i: int) -> float | str:
    """For the targeted hit events[i]: its xy miss distance (m), "missed", or "unresolved" (cut off)."""
    hit = events[i]
    for e in events[i + 1 :]:
        if e["kind"] == "bounce":
            if e["side"] != 1 - hit["player"]:
                return "missed"
            return math.dist(e["pos"][:2], hit["target"])
        # Another hit, or the rally ending, before any table bounce: the ball never landed.
        if e["kind"] in ("hit", "serve", *_RALLY_ENDS):
            return "missed"
    return "unresolved"


def summarize_events(events: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Points, lets, voids, rally lengths, score, faults and landing errors of an event list."""
    rally_lengths: list[int] = []
    hits_in_rally = 0
    final_score = final_games = None
    points_won = [0, 0]
    errors: list[float] = []
    missed = unresolved = 0
    # After a rally's end and before the next serve the ball is dead: a paddle still finishing its swing
    # may touch it (e.g. after a rally voided for length), but that stroke belongs to no rally.
    dead = False
    for i, e in enumerate(events):
        kind = e["kind"]
        if kind == "serve":
            dead = False
        if kind == "hit" and not dead:
            hits_in_rally += 1
            if e["target"] is not None:
                outcome = _landing(events, i)
                if outcome == "missed":
                    missed += 1
                elif outcome == "unresolved":
                    unresolved += 1
                else:
                    errors.append(outcome)
        elif kind == "point":
            rally_lengths.append(hits_in_rally)
            points_won[e["winner"]] += 1
            final_score, final_games = list(e["score"]), list(e["games"])
        if kind in _RALLY_ENDS:
            hits_in_rally = 0
            dead = True
    kinds = Counter(e["kind"] for e in events)
    return {
        "points": kinds["point"],
        "lets": kinds["let"],
        "voids": kinds["void"],
        "hits": kinds["hit"],
        "points_won": points_won,
        "rally_lengths": rally_lengths,
        "mean_rally_length": statistics.fmean(rally_lengths) if rally_lengths else None,
        "final_score": final_score,
        "final_games": final_games,
        "faults_by_reason": dict(Counter(e["reason"] for e in events if e["kind"] == "fault")),
        "landing_error_m": {
            "count": len(errors),
            "mean": statistics.fmean(errors) if errors else None,
            "median": statistics.median(errors) if errors else None,
            "max": max(errors) if errors else None,
            "missed": missed,
            "unresolved": unresolved,
        },
    }


def summarize(rec: Recording) -> dict[str, Any]:
    """summarize_events of the recording, plus its length, rate and player kinds."""
    return {
        "recording": {
            "frames": rec.n_frames,
            "rate_hz": rec.rate_hz,
            "duration_s": rec.duration_s,
            "players": [p["kind"] for p in rec.meta["players"]],
        },
        **summarize_events(rec.events),
    }


def _num(x: float | None, fmt: str = ".3f") -> str:
    return "-" if x is None else format(x, fmt)


def _pair(x: Sequence[int] | None) -> str:
    return "-" if x is None else f"{x[0]}-{x[1]}"


def format_summary(d: Mapping[str, Any]) -> str:
    """Human-readable multi-line text of a summarize() (or summarize_events()) result."""
    lines = []
    if rec := d.get("recording"):
        lines.append(
            f"recording: {rec['frames']} frames at {rec['rate_hz']:g} Hz ({rec['duration_s']:.2f} s), "
            f"players: {', '.join(rec['players'])}"
        )
    lines += [
        f"points: {d['points']} (won {d['points_won'][0]}-{d['points_won'][1]}), "
        f"lets: {d['lets']}, voids: {d['voids']}, hits: {d['hits']}",
        f"score: {_pair(d['final_score'])}, games: {_pair(d['final_games'])}",
        f"rally length (hits per point): mean {_num(d['mean_rally_length'], '.2f')}, "
        f"all: {' '.join(map(str, d['rally_lengths'])) or '-'}",
    ]
    faults = d["faults_by_reason"]
    lines.append(
        "faults: "
        + (", ".join(f"{reason} {n}" for reason, n in sorted(faults.items())) if faults else "none")
    )
    land = d["landing_error_m"]
    lines.append(
        f"landing error vs target (m): mean {_num(land['mean'])}, median {_num(land['median'])}, "
        f"max {_num(land['max'])} over {land['count']} landed; "
        f"{land['missed']} missed the opponent's side, {land['unresolved']} unresolved"
    )
    return "\n".join(lines)
