"""ITTF singles rules: every fault reason, lets, voids, scoring and serve order, each worked out by hand."""

from __future__ import annotations

import pytest

from sim_backend.match.rules import (
    FaultReason,
    GameScore,
    MatchScore,
    OutcomeKind,
    Rally,
    RallyOutcome,
    RallyPhase,
)

# Player 0 owns the x < 0 half, player 1 the x >= 0 half; the table is 2.74 x 1.525 m.
ON_COURT = {0: (-0.6, 0.1, 0.76), 1: (0.6, 0.1, 0.76)}
OVER_COURT = {0: (-0.8, 0.1, 0.9), 1: (0.8, 0.1, 0.9)}
BEHIND_END_LINE = {0: (-1.6, 0.0, 0.85), 1: (1.6, 0.0, 0.85)}
BESIDE_SIDE_LINE = {0: (-0.5, 0.95, 0.9), 1: (0.5, 0.95, 0.9)}
EVENT_DT_S = 0.1


def play(rally: Rally, script: str) -> RallyOutcome | None:
    """Feed `script`'s events 0.1 s apart: hitN strikes from behind N's end line, bN bounces on N's half."""
    result = None
    for i, event in enumerate(script.split(), start=1):
        t_s = i * EVENT_DT_S
        match event:
            case "toss":
                result = rally.toss(t_s)
            case "hit0" | "hit1":
                player = int(event[-1])
                result = rally.hit(player, t_s, BEHIND_END_LINE[player])
            case "b0" | "b1":
                side = int(event[-1])
                result = rally.bounce(side, t_s, ON_COURT[side])
            case "net":
                result = rally.net(t_s)
            case "floor":
                result = rally.floor(t_s)
            case _:
                raise ValueError(f"unknown event {event!r}")
    return result


def assert_point(outcome: RallyOutcome | None, winner: int, fault_by: int, reason: FaultReason) -> None:
    assert outcome is not None
    assert (outcome.kind, outcome.winner, outcome.fault_by, outcome.reason) == (
        OutcomeKind.POINT,
        winner,
        fault_by,
        reason,
    )


@pytest.mark.parametrize(
    ("server", "script", "winner", "fault_by", "reason"),
    [
        # Good serve and return; 1's return bounces twice on 0's court: 0 failed to return.
        pytest.param(0, "toss hit0 b0 b1 hit1 b0 b0", 1, 0, FaultReason.DOUBLE_BOUNCE, id="double-bounce"),
        # Mirror with 1 serving: 0's return bounces twice on 1's court.
        pytest.param(1, "toss hit1 b1 b0 hit0 b1 b1", 0, 1, FaultReason.DOUBLE_BOUNCE, id="double-bounce-s1"),
        # Good serve; the receiver lets it bounce twice on their court.
        pytest.param(0, "toss hit0 b0 b1 b1", 0, 1, FaultReason.DOUBLE_BOUNCE, id="serve-unreturned"),
        # The tossed ball drops on the table, the floor or the net before the server strikes it.
        pytest.param(0, "toss b0", 1, 0, FaultReason.SERVE_MISSED, id="serve-missed-table"),
        pytest.param(0, "toss floor", 1, 0, FaultReason.SERVE_MISSED, id="serve-missed-floor"),
        pytest.param(1, "toss net", 0, 1, FaultReason.SERVE_MISSED, id="serve-missed-net"),
        # The serve goes straight to the receiver's court, or misses the table altogether.
        pytest.param(0, "toss hit0 b1", 1, 0, FaultReason.SERVE_NOT_OWN_SIDE_FIRST, id="serve-direct"),
        pytest.param(1, "toss hit1 b0", 0, 1, FaultReason.SERVE_NOT_OWN_SIDE_FIRST, id="serve-direct-s1"),
        pytest.param(0, "toss hit0 floor", 1, 0, FaultReason.SERVE_NOT_OWN_SIDE_FIRST, id="serve-off-table"),
        # The serve bounces on the server's court, then on it again instead of crossing.
        pytest.param(0, "toss hit0 b0 b0", 1, 0, FaultReason.SERVE_DOUBLE_BOUNCE_OWN_SIDE, id="serve-own-x2"),
        # The serve clips the net and falls back on the server's court, or off the table.
        pytest.param(0, "toss hit0 b0 net b0", 1, 0, FaultReason.SERVE_NET, id="serve-net-own-side"),
        pytest.param(0, "toss hit0 b0 net floor", 1, 0, FaultReason.SERVE_NET, id="serve-net-floor"),
        # Struck into the net before touching the server's court: the court was not touched first.
        pytest.param(0, "toss hit0 net", 1, 0, FaultReason.SERVE_NET, id="serve-net-first"),
        # The serve bounces on the server's court, clears the net and misses the receiver's court.
        pytest.param(0, "toss hit0 b0 floor", 1, 0, FaultReason.OUT, id="serve-long"),
        # The server strikes the serve twice; the receiver strikes the tossed ball.
        pytest.param(0, "toss hit0 hit0", 1, 0, FaultReason.DOUBLE_HIT, id="serve-double-hit"),
        pytest.param(0, "toss hit1", 0, 1, FaultReason.OUT_OF_TURN, id="receiver-hits-toss"),
        # Good serve, bounce on the receiver's court, then the floor: the receiver missed it.
        pytest.param(0, "toss hit0 b0 b1 floor", 0, 1, FaultReason.MISSED, id="missed"),
        # 1's return bounces on 0's court and carries back onto 1's half unreturned: 0 missed it.
        pytest.param(0, "toss hit0 b0 b1 hit1 b0 b1", 1, 0, FaultReason.MISSED, id="missed-spun-back"),
        # 1's return bounces on 1's own court.
        pytest.param(0, "toss hit0 b0 b1 hit1 b1", 0, 1, FaultReason.OWN_SIDE_BOUNCE, id="own-side-bounce"),
        # 1's return lands on the floor without touching 0's court.
        pytest.param(0, "toss hit0 b0 b1 hit1 floor", 0, 1, FaultReason.OUT, id="out"),
        # 1's return clips the net and falls back on 1's court, or onto the floor.
        pytest.param(0, "toss hit0 b0 b1 hit1 net b1", 0, 1, FaultReason.NET, id="net-own-side"),
        pytest.param(0, "toss hit0 b0 b1 hit1 net floor", 0, 1, FaultReason.NET, id="net-floor"),
        # 1 strikes the return twice before it reaches 0's court.
        pytest.param(0, "toss hit0 b0 b1 hit1 hit1", 0, 1, FaultReason.DOUBLE_HIT, id="double-hit"),
        # 1's return already bounced on 0's court, then 1 strikes it again: it was 0's turn.
        pytest.param(0, "toss hit0 b0 b1 hit1 b0 hit1", 0, 1, FaultReason.OUT_OF_TURN, id="out-of-turn"),
        # 1's return clips the net yet lands on 0's court (legal); 0 returns; 1 lets it reach the floor.
        pytest.param(0, "toss hit0 b0 b1 hit1 net b0 hit0 b1 floor", 0, 1, FaultReason.MISSED, id="net-ok"),
    ],
)
def test_rally_faults(server: int, script: str, winner: int, fault_by: int, reason: FaultReason) -> None:
    assert_point(play(Rally(server), script), winner, fault_by, reason)


@pytest.mark.parametrize(
    ("server", "script"),
    [
        # The serve bounces on the server's court, clips the net, lands on the receiver's court.
        (0, "toss hit0 b0 net b1"),
        (1, "toss hit1 b1 net b0"),
        # Touching the net twice on the way is still one net serve.
        (0, "toss hit0 b0 net net b1"),
    ],
)
def test_net_serve_landing_good_is_let(server: int, script: str) -> None:
    rally = Rally(server)
    outcome = play(rally, script)
    assert outcome == RallyOutcome(OutcomeKind.LET, None, None, None, len(script.split()) * EVENT_DT_S)
    assert rally.phase is RallyPhase.ENDED


def test_phases_turns_and_hits_through_a_rally() -> None:
    # (event, phase after it, expected hitter after it, strikes so far), 0 serving.
    rally = Rally(0)
    assert (rally.phase, rally.expected_hitter, rally.hits) == (RallyPhase.AWAITING_SERVE, None, 0)
    steps = [
        ("toss", RallyPhase.SERVE_TOSSED, 0, 0),
        ("hit0", RallyPhase.SERVE_IN_FLIGHT_OWN, 1, 1),
        ("b0", RallyPhase.SERVE_CROSSING, 1, 1),
        ("b1", RallyPhase.RALLY, 1, 1),
        ("hit1", RallyPhase.RALLY, 0, 2),
        ("b0", RallyPhase.RALLY, 0, 2),
        ("hit0", RallyPhase.RALLY, 1, 3),
        ("b1", RallyPhase.RALLY, 1, 3),
        ("floor", RallyPhase.ENDED, None, 3),
    ]
    for event, phase, expected_hitter, hits in steps:
        play(rally, event)
        assert (rally.phase, rally.expected_hitter, rally.hits) == (phase, expected_hitter, hits), event
    assert_point(rally.outcome, 0, 1, FaultReason.MISSED)


def test_outcome_time_is_the_deciding_event() -> None:
    # toss 0.1, hit 0.2, bounce 0.3, then the serve bounces again on 0's court at 0.75 s.
    rally = Rally(0)
    play(rally, "toss hit0 b0")
    outcome = rally.bounce(0, 0.75, ON_COURT[0])
    assert outcome is not None and outcome.t_s == 0.75


def _in_flight_from_1() -> Rally:
    """0 serves, 1 returns: 1's return is in flight toward 0's court, not yet bounced."""
    rally = Rally(0)
    play(rally, "toss hit0 b0 b1 hit1")
    return rally


@pytest.mark.parametrize(
    ("ball_pos", "would_land_on_court", "winner", "fault_by", "reason"),
    [
        # Unknown prediction, ball above 0's court: 0 volleyed.
        (OVER_COURT[0], None, 1, 0, FaultReason.VOLLEY),
        # 0 reaches over the net (ball above 1's half) and the ball was heading for 0's court: volley.
        ((0.2, 0.0, 0.95), True, 1, 0, FaultReason.VOLLEY),
        # Unknown prediction, ball already beyond 0's end line: 1's return was out, point to 0.
        (BEHIND_END_LINE[0], None, 0, 1, FaultReason.OUT),
        # Unknown prediction, ball outside 0's side line: out.
        (BESIDE_SIDE_LINE[0], None, 0, 1, FaultReason.OUT),
        # Above 0's court but predicted to sail long: the prediction wins, 1's return was out.
        (OVER_COURT[0], False, 0, 1, FaultReason.OUT),
    ],
)
def test_strike_before_bounce_on_return(
    ball_pos: tuple[float, float, float],
    would_land_on_court: bool | None,
    winner: int,
    fault_by: int,
    reason: FaultReason,
) -> None:
    rally = _in_flight_from_1()
    assert_point(rally.hit(0, 1.0, ball_pos, would_land_on_court), winner, fault_by, reason)


def test_net_on_return_then_struck_beyond_end_line_is_net() -> None:
    # 1's return clips the net, misses 0's court and 0 strikes it behind the end line: 1 loses, NET.
    rally = _in_flight_from_1()
    rally.net(0.9)
    assert_point(rally.hit(0, 1.0, BEHIND_END_LINE[0]), 0, 1, FaultReason.NET)


@pytest.mark.parametrize(
    ("script", "ball_pos", "would_land_on_court", "winner", "fault_by", "reason"),
    [
        # 0's serve bounced on 0's court; 1 strikes it above 1's court before it bounces: volley.
        ("toss hit0 b0", OVER_COURT[1], None, 0, 1, FaultReason.VOLLEY),
        # Same, but it had sailed past 1's end line: the serve was long, point to 1.
        ("toss hit0 b0", BEHIND_END_LINE[1], None, 1, 0, FaultReason.OUT),
        # Net serve struck by 1 past the end line: the net serve failed.
        ("toss hit0 b0 net", BEHIND_END_LINE[1], None, 1, 0, FaultReason.SERVE_NET),
        # The serve flew over the net without touching 0's court; 1 strikes it over 1's half.
        ("toss hit0", OVER_COURT[1], None, 1, 0, FaultReason.SERVE_NOT_OWN_SIDE_FIRST),
        # 1 reaches over and strikes the serve above 0's court before it bounced there: out of turn.
        ("toss hit0", OVER_COURT[0], True, 0, 1, FaultReason.OUT_OF_TURN),
    ],
)
def test_receiver_strikes_serve_early(
    script: str,
    ball_pos: tuple[float, float, float],
    would_land_on_court: bool | None,
    winner: int,
    fault_by: int,
    reason: FaultReason,
) -> None:
    rally = Rally(0)
    play(rally, script)
    assert_point(rally.hit(1, 1.0, ball_pos, would_land_on_court), winner, fault_by, reason)


def test_net_serve_obstructed_by_receiver_is_let() -> None:
    # ITTF 2.9.1.1: 0's serve bounces on 0's court, clips the net, 1 volleys it above 1's court.
    rally = Rally(0)
    play(rally, "toss hit0 b0 net")
    assert rally.hit(1, 1.0, OVER_COURT[1]) == RallyOutcome(OutcomeKind.LET, None, None, None, 1.0)


def test_events_after_the_outcome_are_ignored() -> None:
    # Serve straight onto 1's court ends the point; later events change nothing.
    rally = Rally(0)
    outcome = play(rally, "toss hit0 b1")
    assert outcome is not None
    later = [
        rally.hit(1, 1.0, OVER_COURT[1]),
        rally.bounce(0, 1.1, ON_COURT[0]),
        rally.net(1.2),
        rally.floor(1.3),
        rally.toss(1.4),
        rally.void("diverged", 1.5),
    ]
    assert all(result is outcome for result in later)
    assert (rally.phase, rally.expected_hitter, rally.hits) == (RallyPhase.ENDED, None, 1)


@pytest.mark.parametrize("script", ["", "toss", "toss hit0 b0 b1 hit1"])
def test_void_replays_without_winner(script: str) -> None:
    rally = Rally(0)
    play(rally, script)
    outcome = rally.void("ball_speed_nan", 2.0)
    assert outcome == RallyOutcome(OutcomeKind.VOID, None, None, "ball_speed_nan", 2.0)
    assert rally.phase is RallyPhase.ENDED


def test_rally_validation() -> None:
    with pytest.raises(ValueError, match="server"):
        Rally(2)
    rally = Rally(0)
    with pytest.raises(RuntimeError, match="toss"):
        rally.bounce(0, 0.1, ON_COURT[0])
    with pytest.raises(RuntimeError, match="toss"):
        rally.hit(0, 0.1, BEHIND_END_LINE[0])
    rally.toss(0.2)
    with pytest.raises(RuntimeError, match="toss"):
        rally.toss(0.3)
    with pytest.raises(ValueError, match="player"):
        rally.hit(2, 0.4, BEHIND_END_LINE[0])
    with pytest.raises(ValueError, match="side"):
        rally.bounce(-1, 0.4, ON_COURT[0])


def test_recorded_values() -> None:
    assert FaultReason.SERVE_DOUBLE_BOUNCE_OWN_SIDE == "serve_double_bounce_own_side"
    assert FaultReason.OUT_OF_TURN == "out_of_turn"
    assert [kind.value for kind in OutcomeKind] == ["point", "let", "void"]
    assert all(reason.value == reason.name.lower() for reason in FaultReason)


def award_all(score: MatchScore, winners: list[int]) -> list[int | None]:
    """Award each point in turn; returns who served each of them."""
    servers = []
    for winner in winners:
        servers.append(score.server)
        score.award(winner)
    return servers


def test_game_won_11_9() -> None:
    # Alternate points to 9-9, then 0 wins two: 10-9 is not over, 11-9 is.
    score = MatchScore()
    award_all(score, [0, 1] * 9)
    assert score.points == (9, 9)
    update = score.award(0)
    assert (update.points, update.game_over) == ((10, 9), False)
    update = score.award(0)
    assert (update.points, update.games, update.game_over, update.match_over) == ((11, 9), (1, 0), True, True)
    assert (update.next_server, score.winner, score.game.winner) == (None, 0, 0)


def test_deuce_needs_two_clear() -> None:
    # 10-10, then 1 wins: 10-11 not over; 0 wins: 11-11; 0 then 0: 12-11 not over, 13-11 over.
    score = MatchScore()
    award_all(score, [0, 1] * 10)
    for winner, points, over in [(1, (10, 11), False), (0, (11, 11), False), (0, (12, 11), False)]:
        update = score.award(winner)
        assert (update.points, update.game_over) == (points, over)
    assert score.award(0).points == (13, 11)
    assert score.winner == 0


def test_deuce_to_12_10() -> None:
    # 10-10, 11-10 (not over: only 1 clear), 12-10 over.
    game = GameScore()
    for _ in range(10):
        game.award(0)
        game.award(1)
    game.award(0)
    assert (game.points, game.game_over) == ((11, 10), False)
    game.award(0)
    assert (game.points, game.game_over, game.winner) == ((12, 10), True, 0)


@pytest.mark.parametrize(
    ("first_server", "servers"),
    [
        # Two serves each: points 1-2 by the first server, 3-4 by the other, 5-6 by the first again.
        (0, [0, 0, 1, 1, 0, 0]),
        (1, [1, 1, 0, 0, 1, 1]),
    ],
)
def test_serve_changes_every_two_points(first_server: int, servers: list[int]) -> None:
    score = MatchScore(first_server=first_server)
    assert award_all(score, [0, 1, 1, 1, 0, 0]) == servers


def test_serve_alternates_every_point_from_10_all() -> None:
    # 20 points reach 10-10 in ten two-serve turns 0,1,0,...,1; so 0 serves at 10-10, then it alternates:
    # 10-10 by 0, 11-10 by 1, 11-11 by 0, 12-11 by 1, 12-12 by 0.
    score = MatchScore(first_server=0)
    expected = [0, 0, 1, 1] * 5 + [0, 1, 0, 1, 0]
    assert award_all(score, [0, 1] * 10 + [0, 1, 0, 1, 0]) == expected
    assert score.points == (13, 12)


def test_best_of_3_switches_first_server() -> None:
    score = MatchScore(first_server=0, n_games=3)
    # Game 1, 0 serving first, 0 wins 11-0; the final score stays on show, game 2 is 1's to serve first.
    servers = award_all(score, [0] * 11)
    assert servers[:4] == [0, 0, 1, 1]
    assert (score.points, score.games, score.game_over, score.match_over, score.server) == (
        (11, 0),
        (1, 0),
        True,
        False,
        1,
    )
    # Game 2, 1 serving first (1, 1, 0, 0, ...), 1 wins 11-0.
    servers = award_all(score, [1] * 11)
    assert servers[:4] == [1, 1, 0, 0]
    assert (score.points, score.games, score.server) == ((0, 11), (1, 1), 0)
    # Game 3, 0 serving first again; 0 wins 11-0 and the match 2-1.
    servers = award_all(score, [0] * 10)
    assert servers[:4] == [0, 0, 1, 1]
    update = score.award(0)
    assert (update.points, update.games, update.game_over, update.match_over, update.next_server) == (
        (11, 0),
        (2, 1),
        True,
        True,
        None,
    )
    assert (score.winner, score.server) == (0, None)
    with pytest.raises(ValueError, match="winner"):
        score.award(1)


@pytest.mark.parametrize(("n_games", "games_to_win"), [(1, 1), (3, 2), (5, 3), (7, 4)])
def test_match_needs_more_than_half_the_games(n_games: int, games_to_win: int) -> None:
    score = MatchScore(n_games=n_games)
    for _ in range(games_to_win - 1):
        award_all(score, [1] * 11)
        assert not score.match_over
    award_all(score, [1] * 11)
    assert (score.match_over, score.winner, score.games) == (True, 1, (0, games_to_win))


def test_lets_and_voids_change_nothing() -> None:
    # 0 wins, 1 wins: 1-1 after two points, so 1 serves points 3 and 4.
    score = MatchScore(first_server=0)
    award_all(score, [0, 1])
    let_rally = Rally(score.server)
    play(let_rally, "toss hit1 b1 net b0")
    void_rally = Rally(score.server)
    void_rally.void("contact_solver_diverged", 0.5)
    for rally in (let_rally, void_rally):
        assert rally.outcome is not None
        assert score.apply(rally.outcome) is None
        assert (score.points, score.games, score.server) == ((1, 1), (0, 0), 1)
    # The replayed point: 1 serves straight onto 0's court, point to 0: 2-1, 1 still serves (point 4).
    point_rally = Rally(score.server)
    outcome = play(point_rally, "toss hit1 b0")
    assert outcome is not None
    update = score.apply(outcome)
    assert update is not None and (update.points, update.next_server) == ((2, 1), 1)


def test_score_validation() -> None:
    with pytest.raises(ValueError, match="first_server"):
        MatchScore(first_server=2)
    with pytest.raises(ValueError, match="first_server"):
        GameScore(first_server=-1)
    for n_games in (0, 2, -3):
        with pytest.raises(ValueError, match="n_games"):
            MatchScore(n_games=n_games)
    score = MatchScore()
    with pytest.raises(ValueError, match="winner"):
        score.award(2)
    game = GameScore()
    for _ in range(11):
        game.award(0)
    with pytest.raises(ValueError, match="winner"):
        game.award(1)
