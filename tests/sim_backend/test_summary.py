"""Match summary from a hand-built event list whose statistics are worked out below by hand."""

from __future__ import annotations

from typing import Any

import pytest

from sim_backend.io.summary import format_summary, summarize, summarize_events
from tests.sim_backend.test_recording import make_recording

Z = 0.78  # ball centre height at a bounce


def hit(t: float, player: int, target: tuple[float, float] | None = None) -> dict[str, Any]:
    return {
        "t": t,
        "kind": "hit",
        "player": player,
        "pos": [0.0, 0.0, 1.0],
        "vel_in": [1.0, 0.0, 0.0],
        "vel_out": [-1.0, 0.0, 1.0],
        "target": None if target is None else list(target),
        "skill": None,
    }


def bounce(t: float, side: int, x: float, y: float) -> dict[str, Any]:
    return {"t": t, "kind": "bounce", "side": side, "pos": [x, y, Z]}


def point(t: float, winner: int, score: list[int], reason: str) -> dict[str, Any]:
    return {"t": t, "kind": "point", "winner": winner, "score": score, "games": [0, 0], "reason": reason}


def fault(t: float, player: int, reason: str) -> dict[str, Any]:
    return {"t": t, "kind": "fault", "player": player, "reason": reason}


# Times start at 0.6 s, inside the synthetic recording (which starts at 0.25 s).
EVENTS = [
    # Point 1, 3 hits. Player 1's return aims at (-1.0, 0.3) on side 0 and bounces at (-1.3, 0.7):
    # error hypot(0.3, 0.4) = 0.5 m. Player 0's reply goes into the net and falls back on side 0: missed.
    {"t": 0.60, "kind": "serve", "player": 0},
    hit(0.62, 0),
    bounce(0.80, 0, -0.6, 0.1),
    bounce(1.10, 1, 0.8, 0.2),
    hit(1.40, 1, target=(-1.0, 0.3)),
    bounce(1.70, 0, -1.3, 0.7),
    hit(1.90, 0, target=(1.0, -0.2)),
    {"t": 2.00, "kind": "net", "pos": [0.0, -0.1, 0.85]},
    bounce(2.05, 0, -0.2, -0.1),
    fault(2.05, 0, "net"),
    point(2.05, 1, [0, 1], "net"),
    # A let: its hit belongs to no point, and the rally count starts again.
    {"t": 2.50, "kind": "serve", "player": 0},
    hit(2.52, 0),
    bounce(2.70, 0, -0.5, 0.0),
    {"t": 2.85, "kind": "net", "pos": [0.0, 0.0, 0.92]},
    bounce(2.95, 1, 0.4, 0.0),
    {"t": 3.00, "kind": "let"},
    # Point 2, 4 hits. (-0.9, -0.4) -> (-0.9, -0.1): 0.3 m. (1.1, 0.2) -> (1.5, 0.5): hypot(0.4, 0.3) = 0.5 m.
    # Player 1's last ball lands on the floor, not the table: missed.
    {"t": 3.10, "kind": "serve", "player": 0},
    hit(3.12, 0),
    bounce(3.30, 0, -0.7, 0.0),
    bounce(3.50, 1, 0.6, 0.0),
    hit(3.70, 1, target=(-0.9, -0.4)),
    bounce(4.00, 0, -0.9, -0.1),
    hit(4.30, 0, target=(1.1, 0.2)),
    bounce(4.50, 1, 1.5, 0.5),
    hit(4.80, 1, target=(-1.0, 0.0)),
    {"t": 5.10, "kind": "floor", "pos": [-2.5, 0.0, 0.02]},
    fault(5.10, 1, "out"),
    point(5.10, 0, [1, 1], "out"),
    # A void: its hit counts as a hit, but it ends no point.
    {"t": 5.50, "kind": "serve", "player": 1},
    hit(5.52, 1),
    {"t": 6.00, "kind": "void", "reason": "ball_stuck"},
    # Point 3, 3 hits. Player 1 volleys player 0's targeted ball before it bounces: that hit missed.
    {"t": 6.10, "kind": "serve", "player": 1},
    hit(6.12, 1),
    bounce(6.30, 1, 0.6, 0.0),
    bounce(6.50, 0, -0.7, 0.0),
    hit(6.60, 0, target=(0.8, 0.0)),
    hit(6.70, 1),
    fault(6.70, 1, "volley"),
    point(6.70, 0, [2, 1], "volley"),
    # The recording ends while this targeted serve is in the air: unresolved, not missed.
    {"t": 7.00, "kind": "serve", "player": 1},
    hit(7.02, 1, target=(-1.2, 0.1)),
]

# 3 + 1 (let) + 4 + 1 (void) + 3 + 1 (trailing) hits; errors 0.5, 0.3, 0.5.
EXPECTED = {
    "points": 3,
    "lets": 1,
    "voids": 1,
    "hits": 13,
    "points_won": [2, 1],
    "rally_lengths": [3, 4, 3],
    "final_score": [2, 1],
    "final_games": [0, 0],
    "faults_by_reason": {"net": 1, "out": 1, "volley": 1},
}


def test_summarize_events() -> None:
    d = summarize_events(EVENTS)
    assert {k: d[k] for k in EXPECTED} == EXPECTED
    assert d["mean_rally_length"] == pytest.approx(10 / 3)
    land = d["landing_error_m"]
    assert (land["count"], land["missed"], land["unresolved"]) == (3, 3, 1)
    assert land["mean"] == pytest.approx(1.3 / 3)
    assert land["median"] == pytest.approx(0.5)
    assert land["max"] == pytest.approx(0.5)


def test_summarize_recording() -> None:
    rec = make_recording(n_frames=840, events=EVENTS)
    rec.validate()
    d = summarize(rec)
    assert d["recording"] == {
        "frames": 840,
        "rate_hz": 120.0,
        "duration_s": pytest.approx(839 / 120),
        "players": ["humanoid", "floating"],
    }
    assert {k: d[k] for k in EXPECTED} == EXPECTED


def test_no_events() -> None:
    d = summarize_events([])
    assert d["points"] == 0 and d["rally_lengths"] == [] and d["mean_rally_length"] is None
    assert d["final_score"] is None
    assert d["landing_error_m"] == {
        "count": 0,
        "mean": None,
        "median": None,
        "max": None,
        "missed": 0,
        "unresolved": 0,
    }
    assert "score: -, games: -" in format_summary(d)


def test_format_summary() -> None:
    text = format_summary(summarize(make_recording(n_frames=840, events=EVENTS)))
    assert text.splitlines() == [
        "recording: 840 frames at 120 Hz (6.99 s), players: humanoid, floating",
        "points: 3 (won 2-1), lets: 1, voids: 1, hits: 13",
        "score: 2-1, games: 0-0",
        "rally length (hits per point): mean 3.33, all: 3 4 3",
        "faults: net 1, out 1, volley 1",
        "landing error vs target (m): mean 0.433, median 0.500, max 0.500 over 3 landed; "
        "3 missed the opponent's side, 1 unresolved",
    ]
