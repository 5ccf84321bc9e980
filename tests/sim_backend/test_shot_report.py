"""Which listed shots were played as planned (sim_backend.match.shot_report), on events written by hand
and on a simulated match whose landings the test measures itself."""

from __future__ import annotations

import math

import pytest

from sim_backend.match.loop import simulate
from sim_backend.match.shot_report import AS_PLANNED, NOT_PLAYED, OFF_TABLE, OTHER_STROKE, shot_report
from sim_backend.settings import MatchSettings, PlayerSpec, Shot


def _hit(t, player, skill, target, shot, played=None, why=None):
    e = {"t": t, "kind": "hit", "player": player, "pos": [-1.5, 0.0, 0.9], "vel_in": [4.0, 0.0, 0.0],
         "vel_out": [-5.0, 0.0, 1.0], "target": list(target), "skill": skill, "shot": shot,
         "played": played or skill}  # fmt: skip
    if why:
        e["why"] = why
    return e


SHOTS = (
    Shot("forehand_drive", (0.9, 0.3), 0),
    Shot("backhand_push", (0.6, -0.2), 0),
    Shot("forehand_smash", (1.0, 0.0), 0),
    Shot("forehand_push", (0.5, 0.0), 0),
    Shot("backhand_drive", (0.8, 0.4), 0),
    Shot("forehand_drive", (0.7, 0.0), 0),
)


def test_each_kind_of_result_is_told_apart_from_the_events():
    events = [
        {"t": 0.0, "kind": "serve", "player": 1},
        # Shot 0 as planned: lands on player 1's half (side 1) 0.3 m beyond and 0.4 m beside its target.
        _hit(1.0, 0, "forehand_drive", (0.9, 0.3), 0),
        {"t": 1.4, "kind": "bounce", "side": 1, "pos": [1.2, 0.7, 0.78]},
        # Shot 1 played as a backhand drive instead, with the player's reason; into the net, then over.
        _hit(2.0, 1, "forehand_drive", (-0.8, 0.0), None),
        {"t": 2.3, "kind": "bounce", "side": 0, "pos": [-0.9, 0.1, 0.78]},
        _hit(
            2.8,
            0,
            "backhand_push",
            (0.6, -0.2),
            1,
            played="backhand_drive",
            why="its stance was 0.62 m beyond",
        ),
        {"t": 3.0, "kind": "net", "pos": [0.0, -0.1, 0.9]},
        {"t": 3.2, "kind": "bounce", "side": 1, "pos": [0.6, -0.2, 0.78]},
        # Shot 2 struck, into the net, down on its own side.
        _hit(4.0, 0, "forehand_smash", (1.0, 0.0), 2),
        {"t": 4.2, "kind": "net", "pos": [0.0, 0.0, 0.85]},
        {"t": 4.3, "kind": "bounce", "side": 0, "pos": [-0.2, 0.0, 0.78]},
        {"t": 4.4, "kind": "fault", "player": 0, "reason": "own court"},
        {"t": 4.4, "kind": "point", "winner": 1, "score": [0, 1], "games": [0, 0], "reason": "own court"},
        # Shot 3 struck long: the floor before any bounce.
        _hit(6.0, 0, "forehand_push", (0.5, 0.0), 3),
        {"t": 6.8, "kind": "floor", "pos": [2.5, 0.0, 0.0]},
        {"t": 6.8, "kind": "point", "winner": 1, "score": [0, 2], "games": [0, 0], "reason": "out"},
        # Shot 4: its point voided before the ball came down.
        _hit(8.0, 0, "backhand_drive", (0.8, 0.4), 4),
        {"t": 8.1, "kind": "void", "reason": "fall: player 1's pelvis is below 0.55 m"},
        # Shot 5: never struck.
    ]
    r = shot_report(events, SHOTS)
    assert [x.status for x in r] == [AS_PLANNED, OTHER_STROKE, OFF_TABLE, OFF_TABLE, OFF_TABLE, NOT_PLAYED]
    assert r[0].landing_error_m == pytest.approx(math.hypot(0.3, 0.4))
    assert "0.50 m from the target" in r[0].text and r[0].text.startswith("t = 1.00 s")
    assert r[1].played == "backhand_drive" and r[1].landing_error_m == pytest.approx(0.0)
    assert "backhand drive instead (its stance was 0.62 m beyond)" in r[1].text
    assert "own court" in r[2].text and "went out" in r[3].text and "voided (fall" in r[4].text
    assert r[5].played is None and "not played" in r[5].text


def test_a_simulated_match_reports_its_listed_shots_where_they_landed():
    # The match of test_match's listed shots: a precise listed player, a sloppy opponent.
    players = (PlayerSpec(normal_noise_rad=0.01, speed_noise=0.007), PlayerSpec(normal_noise_rad=0.06))
    rec = simulate(MatchSettings(mode="match", points=4, seed=9, shots=SHOTS, players=players))
    report = shot_report(rec.events, SHOTS)
    hits = [e for e in rec.events if e["kind"] == "hit" and e.get("shot") is not None]
    assert [e["shot"] for e in hits] == list(range(len(hits)))  # in list order, each once
    assert all(
        e["played"] == SHOTS[e["shot"]].skill for e in hits
    )  # a floating paddle plays what it is asked
    for e in hits:
        k = rec.events.index(e)
        bounce = next(b for b in rec.events[k + 1 :] if b["kind"] in ("bounce", "hit", "point", "void"))
        result = report[e["shot"]]
        if bounce["kind"] == "bounce" and bounce["side"] == 1:
            assert result.status == AS_PLANNED
            assert result.landing_error_m == pytest.approx(
                math.dist(bounce["pos"][:2], SHOTS[e["shot"]].target_xy)
            )
        else:
            assert result.status == OFF_TABLE
    assert all(r.status == NOT_PLAYED for r in report[len(hits) :])
    assert sum(r.status == AS_PLANNED for r in report) >= 4


def test_a_shot_whose_spin_was_not_aimed_for_says_so_and_why():
    from types import SimpleNamespace

    from sim_backend.match.loop import hit_detail
    from sim_backend.players.humanoid import HumanoidRuntime

    shots = (
        Shot("forehand_push", (0.6, 0.0), 0, spin="top"),
        Shot("forehand_drive", (0.9, 0.3), 0, spin="top"),
    )
    # The whole-body player aimed the push's face without the topspin (none gives it), the drive's with it.
    push = SimpleNamespace(
        spin="top", segment=SimpleNamespace(choice=SimpleNamespace(skill="forehand_push"), spin="")
    )
    drive = SimpleNamespace(
        spin="top", segment=SimpleNamespace(choice=SimpleNamespace(skill="forehand_drive"), spin="top")
    )
    runtime = HumanoidRuntime.__new__(HumanoidRuntime)
    runtime.controller = push
    missed = HumanoidRuntime.missed_spin(runtime)
    assert missed == "no face of the forehand push gives it and lands"
    runtime.controller = drive
    assert HumanoidRuntime.missed_spin(runtime) is None
    player = SimpleNamespace(played_skill=lambda: ("forehand_push", None), missed_spin=lambda: missed)
    assert hit_detail(player, shots[0], 0) == {"shot": 0, "played": "forehand_push", "spin_missed": missed}
    assert "spin_missed" not in hit_detail(player, Shot("forehand_push", (0.6, 0.0), 0), 0)  # no spin asked
    events = [
        {"t": 0.0, "kind": "serve", "player": 1},
        _hit(1.0, 0, "forehand_push", (0.6, 0.0), 0) | {"spin_missed": missed},
        {"t": 1.4, "kind": "bounce", "side": 1, "pos": [0.6, 0.0, 0.78]},
        _hit(2.0, 0, "forehand_drive", (0.9, 0.3), 1),
        {"t": 2.4, "kind": "bounce", "side": 1, "pos": [0.9, 0.3, 0.78]},
    ]
    r = shot_report(events, shots)
    assert [x.status for x in r] == [AS_PLANNED, AS_PLANNED]
    assert r[0].text.endswith("without the topspin asked (no face of the forehand push gives it and lands)")
    assert "without" not in r[1].text
