"""ITTF singles rules as state machines fed by the physics: `Rally` judges one point, `MatchScore` the score.

The physics reports contacts (toss, paddle strikes, table bounces, net, floor) with their times; `Rally`
turns them into an outcome (point, let or void) and `MatchScore` into points, games and the serve order.
Simulation simplification: players keep their ends for the whole match (player 0 on x < 0, see
`sim_backend.world.dimensions`), so the change of ends between games and in the deciding game is not modelled.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, StrEnum

from sim_backend.world.dimensions import TABLE, side_of_x


class FaultReason(StrEnum):
    """Why a point was lost; the values are stored in recordings."""

    SERVE_NOT_OWN_SIDE_FIRST = "serve_not_own_side_first"
    SERVE_DOUBLE_BOUNCE_OWN_SIDE = "serve_double_bounce_own_side"
    SERVE_NET = "serve_net"
    SERVE_MISSED = "serve_missed"
    NET = "net"
    OUT = "out"
    OWN_SIDE_BOUNCE = "own_side_bounce"
    DOUBLE_BOUNCE = "double_bounce"
    MISSED = "missed"
    VOLLEY = "volley"
    DOUBLE_HIT = "double_hit"
    OUT_OF_TURN = "out_of_turn"


class OutcomeKind(StrEnum):
    """How a rally ended: a point, a let (replayed) or a void (the physics diverged; replayed)."""

    POINT = "point"
    LET = "let"
    VOID = "void"


class RallyPhase(Enum):
    """Where a rally stands; the serve phases follow ITTF 2.6.3, RALLY is a return in flight."""

    AWAITING_SERVE = "awaiting_serve"
    SERVE_TOSSED = "serve_tossed"
    SERVE_IN_FLIGHT_OWN = "serve_in_flight_own"
    SERVE_CROSSING = "serve_crossing"
    RALLY = "rally"
    ENDED = "ended"


@dataclass(frozen=True)
class RallyOutcome:
    """The end of a rally; `winner` and `fault_by` are None for a let or a void."""

    kind: OutcomeKind
    winner: int | None
    fault_by: int | None
    reason: FaultReason | str | None
    t_s: float


def _check_player(value: int, name: str) -> None:
    if value not in (0, 1):
        raise ValueError(f"{name} must be 0 or 1, got {value!r}")


def _above_court(player: int, ball_pos: tuple[float, float, float]) -> bool:
    """Whether the ball's centre is over `player`'s half of the playing surface."""
    x, y, _ = ball_pos
    return side_of_x(x) == player and abs(x) <= TABLE.half_length_m and abs(y) <= TABLE.half_width_m


class Rally:
    """One point, from the serve's toss to its outcome; each event returns the outcome once there is one."""

    def __init__(self, server: int) -> None:
        _check_player(server, "server")
        self.server = server
        self.phase = RallyPhase.AWAITING_SERVE
        self.expected_hitter: int | None = None
        self.hits = 0
        self.outcome: RallyOutcome | None = None
        self._striker = server
        # Both describe the ball in flight since the last strike.
        self._net_touched = False
        self._bounced_on_receiver = False

    @property
    def receiver(self) -> int:
        return 1 - self.server

    def toss(self, t_s: float) -> RallyOutcome | None:
        """The server releases the ball: the serve starts."""
        if self.outcome is not None:
            return self.outcome
        if self.phase is not RallyPhase.AWAITING_SERVE:
            raise RuntimeError("toss() called twice in one rally")
        self.phase = RallyPhase.SERVE_TOSSED
        self.expected_hitter = self.server
        return None

    def hit(
        self,
        player: int,
        t_s: float,
        ball_pos: tuple[float, float, float],
        would_land_on_court: bool | None = None,
    ) -> RallyOutcome | None:
        """`player`'s paddle struck the ball at `ball_pos`.

        `would_land_on_court`: would the unstruck ball have bounced on `player`'s court (None: unknown)?
        """
        _check_player(player, "player")
        if self.outcome is not None:
            return self.outcome
        self._require_toss("hit")
        if self.phase is RallyPhase.SERVE_TOSSED:
            if player != self.server:
                return self._fault(player, FaultReason.OUT_OF_TURN, t_s)
            self._strike(player)
            self.phase = RallyPhase.SERVE_IN_FLIGHT_OWN
            return None
        if player == self._striker:
            # Once the ball bounced on the opponent's court it is theirs to strike.
            reason = FaultReason.OUT_OF_TURN if self._bounced_on_receiver else FaultReason.DOUBLE_HIT
            return self._fault(player, reason, t_s)
        if self.phase is RallyPhase.SERVE_IN_FLIGHT_OWN:
            if side_of_x(ball_pos[0]) == player:
                # The serve crossed the net without touching the server's court.
                return self._fault(self.server, FaultReason.SERVE_NOT_OWN_SIDE_FIRST, t_s)
            return self._fault(player, FaultReason.OUT_OF_TURN, t_s)
        if self._bounced_on_receiver:
            self._strike(player)
            return None
        # Struck before it bounced on the striker's court (ITTF 2.5.8 obstruction).
        if would_land_on_court is None:
            would_land_on_court = _above_court(player, ball_pos)
        if not would_land_on_court:
            return self._fault(self._striker, self._missed_court_reason(), t_s)
        if self.phase is RallyPhase.SERVE_CROSSING and self._net_touched:
            # ITTF 2.9.1.1: a net serve obstructed by the receiver is a let, not a fault.
            return self._end(OutcomeKind.LET, None, None, t_s)
        return self._fault(player, FaultReason.VOLLEY, t_s)

    def bounce(self, side: int, t_s: float, pos: tuple[float, float, float]) -> RallyOutcome | None:
        """The ball touched the table top on `side`'s half at `pos`."""
        _check_player(side, "side")
        if self.outcome is not None:
            return self.outcome
        self._require_toss("bounce")
        opponent = 1 - self._striker
        match self.phase:
            case RallyPhase.SERVE_TOSSED:
                return self._fault(self.server, FaultReason.SERVE_MISSED, t_s)
            case RallyPhase.SERVE_IN_FLIGHT_OWN:
                if side != self.server:
                    return self._fault(self.server, FaultReason.SERVE_NOT_OWN_SIDE_FIRST, t_s)
                self.phase = RallyPhase.SERVE_CROSSING
            case RallyPhase.SERVE_CROSSING:
                if side != opponent:
                    reason = (
                        FaultReason.SERVE_NET
                        if self._net_touched
                        else FaultReason.SERVE_DOUBLE_BOUNCE_OWN_SIDE
                    )
                    return self._fault(self.server, reason, t_s)
                if self._net_touched:
                    return self._end(OutcomeKind.LET, None, None, t_s)
                self.phase = RallyPhase.RALLY
                self._bounced_on_receiver = True
            case RallyPhase.RALLY if self._bounced_on_receiver:
                # A ball drawn back over the net by spin is still the receiver's to return.
                reason = FaultReason.DOUBLE_BOUNCE if side == opponent else FaultReason.MISSED
                return self._fault(opponent, reason, t_s)
            case RallyPhase.RALLY:
                if side != opponent:
                    reason = FaultReason.NET if self._net_touched else FaultReason.OWN_SIDE_BOUNCE
                    return self._fault(self._striker, reason, t_s)
                self._bounced_on_receiver = True
        return None

    def net(self, t_s: float) -> RallyOutcome | None:
        """The ball touched the net or a post."""
        if self.outcome is not None:
            return self.outcome
        self._require_toss("net")
        if self.phase is RallyPhase.SERVE_TOSSED:
            return self._fault(self.server, FaultReason.SERVE_MISSED, t_s)
        if self.phase is RallyPhase.SERVE_IN_FLIGHT_OWN:
            # The serve must touch the server's court first; the net assembly is not part of it.
            return self._fault(self.server, FaultReason.SERVE_NET, t_s)
        self._net_touched = True
        return None

    def floor(self, t_s: float) -> RallyOutcome | None:
        """The ball touched the floor or anything that is not table, net or paddle."""
        if self.outcome is not None:
            return self.outcome
        self._require_toss("floor")
        if self.phase is RallyPhase.SERVE_TOSSED:
            return self._fault(self.server, FaultReason.SERVE_MISSED, t_s)
        if self._bounced_on_receiver:
            return self._fault(1 - self._striker, FaultReason.MISSED, t_s)
        return self._fault(self._striker, self._missed_court_reason(), t_s)

    def void(self, reason: str, t_s: float) -> RallyOutcome:
        """The physics diverged: the point is replayed without score."""
        if self.outcome is not None:
            return self.outcome
        return self._end(OutcomeKind.VOID, None, reason, t_s)

    def _require_toss(self, event: str) -> None:
        if self.phase is RallyPhase.AWAITING_SERVE:
            raise RuntimeError(f"{event}() before toss()")

    def _strike(self, player: int) -> None:
        self._striker = player
        self.expected_hitter = 1 - player
        self.hits += 1
        self._net_touched = False
        self._bounced_on_receiver = False
        self.phase = RallyPhase.RALLY

    def _missed_court_reason(self) -> FaultReason:
        """Why the striker loses when the ball leaves play before touching the opponent's court."""
        if self.phase is RallyPhase.SERVE_IN_FLIGHT_OWN:
            return FaultReason.SERVE_NOT_OWN_SIDE_FIRST
        if self.phase is RallyPhase.SERVE_CROSSING:
            return FaultReason.SERVE_NET if self._net_touched else FaultReason.OUT
        return FaultReason.NET if self._net_touched else FaultReason.OUT

    def _fault(self, player: int, reason: FaultReason, t_s: float) -> RallyOutcome:
        return self._end(OutcomeKind.POINT, 1 - player, reason, t_s, fault_by=player)

    def _end(
        self,
        kind: OutcomeKind,
        winner: int | None,
        reason: FaultReason | str | None,
        t_s: float,
        fault_by: int | None = None,
    ) -> RallyOutcome:
        self.outcome = RallyOutcome(kind, winner, fault_by, reason, t_s)
        self.phase = RallyPhase.ENDED
        self.expected_hitter = None
        return self.outcome


@dataclass(frozen=True)
class ScoreUpdate:
    """The score right after a point was awarded; `next_server` is None once the match is over."""

    points: tuple[int, int]
    games: tuple[int, int]
    game_over: bool
    match_over: bool
    next_server: int | None


class GameScore:
    """One game: 11 points, 2 clear; the serve passes every 2 points, and every point from 10-10."""

    POINTS_TO_WIN = 11

    def __init__(self, first_server: int = 0) -> None:
        _check_player(first_server, "first_server")
        self.first_server = first_server
        self._points = [0, 0]

    @property
    def points(self) -> tuple[int, int]:
        return (self._points[0], self._points[1])

    @property
    def winner(self) -> int | None:
        a, b = self._points
        if max(a, b) >= self.POINTS_TO_WIN and abs(a - b) >= 2:
            return 0 if a > b else 1
        return None

    @property
    def game_over(self) -> bool:
        return self.winner is not None

    @property
    def server(self) -> int:
        """Who serves the next point of this game (ITTF 2.13.3)."""
        played = sum(self._points)
        deuce = min(self._points) >= self.POINTS_TO_WIN - 1
        # Both counts are even at 10-10, where the first server serves again, so the switch is seamless.
        turns = played if deuce else played // 2
        return self.first_server if turns % 2 == 0 else 1 - self.first_server

    def award(self, winner: int) -> None:
        """Give `winner` a point."""
        _check_player(winner, "winner")
        if self.game_over:
            raise ValueError("winner: the game is already over")
        self._points[winner] += 1


class MatchScore:
    """Best of `n_games` games; the player who served first in a game receives first in the next."""

    def __init__(self, first_server: int = 0, n_games: int = 1) -> None:
        _check_player(first_server, "first_server")
        if n_games < 1 or n_games % 2 == 0:
            raise ValueError(f"n_games must be a positive odd number, got {n_games!r}")
        self.n_games = n_games
        self.game = GameScore(first_server)
        self._games = [0, 0]

    @property
    def points(self) -> tuple[int, int]:
        """Points in the current game; a finished game stays on show until the next award."""
        return self.game.points

    @property
    def games(self) -> tuple[int, int]:
        return (self._games[0], self._games[1])

    @property
    def game_over(self) -> bool:
        return self.game.game_over

    @property
    def winner(self) -> int | None:
        for player in (0, 1):
            if self._games[player] > self.n_games // 2:
                return player
        return None

    @property
    def match_over(self) -> bool:
        return self.winner is not None

    @property
    def server(self) -> int | None:
        """Who serves the next point; None once the match is over."""
        if self.match_over:
            return None
        if self.game.game_over:
            return 1 - self.game.first_server
        return self.game.server

    def award(self, winner: int) -> ScoreUpdate:
        """Give `winner` a point, starting the next game first if the last one is over."""
        _check_player(winner, "winner")
        if self.match_over:
            raise ValueError("winner: the match is already over")
        if self.game.game_over:
            self.game = GameScore(1 - self.game.first_server)
        self.game.award(winner)
        if self.game.game_over:
            self._games[winner] += 1
        return ScoreUpdate(self.points, self.games, self.game_over, self.match_over, self.server)

    def apply(self, outcome: RallyOutcome) -> ScoreUpdate | None:
        """Score a rally: a point is awarded; a let or a void changes nothing and gives None."""
        if outcome.winner is None:
            return None
        return self.award(outcome.winner)
