"""What to simulate: typed, validated settings for a rally or a match (the add-on's one call takes these)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from sim_backend.io.poses import PoseError, load_poses
from sim_backend.strategy.base import Shot
from sim_backend.strategy.registry import DEFAULT_STRATEGY, strategy_problem
from sim_backend.world.dimensions import GRAVITY_MPS2
from sim_backend.world.physics import BallPhysics

MODES = ("rally", "match")
# "person": a paddle following a person's poses (sim_backend.players.person), from PlayerSpec.poses.
PLAYER_KINDS = ("floating", "humanoid", "person")
LIVE_POSES = "live"  # a person's `poses` when they come live (sim_backend.match.live), not from a file
# A floating player's limits by name (the profiles: sim_backend.players.limits.LIMIT_PROFILES).
LIMITS = ("none", "human")
# The controller name of the whole-body controller (PlayerSpec.controller, `simulate --controller wbc`).
WBC_CONTROLLER = "wbc"


class SettingsError(ValueError):
    """Invalid settings; the message names the field."""


@dataclass(frozen=True)
class PlayerSpec:
    """One player: `floating` (a paddle with no body), `humanoid` or `person` (a paddle following the pose
    file `poses`); handedness and height for humanoids."""

    kind: str = "floating"
    handedness: str = "right"
    height_m: float = 1.75
    # Stroke imprecision of a floating paddle: face tilt (rad, std) and racket speed error (fraction, std).
    normal_noise_rad: float = 0.03
    speed_noise: float = 0.02
    # A humanoid's controller: "" for the shipped learned tracker, a bundle path, "wbc" (the whole-body
    # controller, sim_backend.wbc) or "none" (holds its ready pose).
    controller: str = ""
    # How the player chooses each shot: a name in sim_backend.strategy.registry.STRATEGIES or a bundle path.
    strategy: str = DEFAULT_STRATEGY
    # A floating player's limits (sim_backend.players.limits): "none" returns every ball the planner can,
    # "human" reacts, moves, reaches and swings like a club player, so a wide or fast ball can beat it.
    limits: str = "none"
    # A learned strategy's sampling knobs (sim_backend.strategy.cvae.Style): the decoder's temperature, the
    # targets' spread about the middle of the far half, aggressiveness (-1 safest, 1 riskiest of 8 samples)
    # and a weight per skill (in catalog order; 0 never plays it).
    temperature: float = 1.0
    target_spread: float = 1.0
    aggressiveness: float = 0.0
    skill_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0)
    # A person's pose file (CSV or JSON, sim_backend.io.poses): the paddle's pose over time; LIVE_POSES: the
    # poses arrive while the match plays (sim_backend.match.live).
    poses: str = ""

    def style(self):
        from sim_backend.strategy.cvae import Style

        return Style(self.temperature, self.target_spread, self.aggressiveness, tuple(self.skill_weights))

    def validate(self, where: str) -> None:
        if self.kind not in PLAYER_KINDS:
            raise SettingsError(
                f"{where}.kind: unknown player kind {self.kind!r}; known: {', '.join(PLAYER_KINDS)}"
            )
        if self.kind == "person":
            if not isinstance(self.poses, str) or not self.poses:
                raise SettingsError(f"{where}.poses: a person needs a pose file (CSV or JSON)")
            try:
                if self.poses != LIVE_POSES:
                    load_poses(self.poses)
            except PoseError as e:
                raise SettingsError(f"{where}.poses: {e}") from None
        if self.handedness not in ("right", "left"):
            raise SettingsError(f"{where}.handedness must be 'right' or 'left', got {self.handedness!r}")
        if not (math.isfinite(self.height_m) and 1.4 <= self.height_m <= 2.1):
            raise SettingsError(f"{where}.height_m must be between 1.4 and 2.1 m, got {self.height_m!r}")
        if not isinstance(self.controller, str):
            raise SettingsError(
                f"{where}.controller must be a bundle path, '', '{WBC_CONTROLLER}' or 'none', got {self.controller!r}"
            )
        problem = strategy_problem(self.strategy)
        if problem is not None:
            raise SettingsError(f"{where}.strategy: {problem}")
        problem = self.style().problem()
        if problem is not None:
            raise SettingsError(
                f"{where}.{problem.removeprefix('style.')}".replace(".spread", ".target_spread")
            )
        if self.limits not in LIMITS:
            raise SettingsError(f"{where}.limits: unknown limits {self.limits!r}; known: {', '.join(LIMITS)}")
        for name, hi in (("normal_noise_rad", 0.2), ("speed_noise", 0.5)):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v <= hi):
                raise SettingsError(f"{where}.{name} must be between 0 and {hi}, got {v!r}")


def _check_shot(shot: Shot, where: str) -> None:
    problem = shot.problem(where)
    if problem is not None:
        raise SettingsError(problem)


# A 2.4 m/s toss: about 29 cm above the hand.
DEFAULT_TOSS_HEIGHT_M = 2.4**2 / (2 * GRAVITY_MPS2)


@dataclass(frozen=True)
class MatchSettings:
    """A simulation request. `points`: rallies to play (rally mode) or at most this many points (match)."""

    mode: str = "match"
    points: int = 5
    n_games: int = 1
    seed: int = 0
    players: tuple[PlayerSpec, PlayerSpec] = (PlayerSpec(), PlayerSpec())
    shots: tuple[Shot, ...] = ()
    first_server: int = 0
    rate_hz: float = 120.0
    max_rally_s: float = 120.0
    between_points_s: float = 1.0
    physics: BallPhysics = field(default_factory=BallPhysics)
    # Serves: where they land on the receiver's court, from the receiver's view (depth from the net,
    # y to the receiver's left), each None for random (depth 0.6-1.1 m, y within 0.45 m); and how
    # high the ball is tossed above the hand (the rules ask for at least 16 cm).
    serve_depth_m: float | None = None
    serve_y_m: float | None = None
    toss_height_m: float = DEFAULT_TOSS_HEIGHT_M

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        if self.mode not in MODES:
            raise SettingsError(f"mode: unknown mode {self.mode!r}; known: {', '.join(MODES)}")
        if not isinstance(self.points, int) or self.points < 1:
            raise SettingsError(f"points must be a positive integer, got {self.points!r}")
        if not isinstance(self.n_games, int) or self.n_games < 1 or self.n_games % 2 == 0:
            raise SettingsError(f"n_games must be a positive odd integer, got {self.n_games!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise SettingsError(f"seed must be a non-negative integer, got {self.seed!r}")
        if len(self.players) != 2:
            raise SettingsError(f"players: need exactly 2 players, got {len(self.players)}")
        for i, p in enumerate(self.players):
            p.validate(f"players[{i}]")
        for i, s in enumerate(self.shots):
            _check_shot(s, f"shots[{i}]")
        if self.first_server not in (0, 1):
            raise SettingsError(f"first_server must be 0 or 1, got {self.first_server!r}")
        for name, lo, hi in (
            ("rate_hz", 120.0, 1200.0),
            ("max_rally_s", 1.0, 600.0),
            ("between_points_s", 0.0, 10.0),
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                raise SettingsError(f"{name} must be between {lo} and {hi}, got {v!r}")
        for name, lo, hi in (("serve_depth_m", 0.2, 1.3), ("serve_y_m", -0.7, 0.7)):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                raise SettingsError(f"{name} must be None (random) or between {lo} and {hi} m, got {v!r}")
        v = self.toss_height_m
        if not (isinstance(v, int | float) and math.isfinite(v) and 0.16 <= v <= 1.0):
            raise SettingsError(
                f"toss_height_m must be between 0.16 (the rules' minimum) and 1.0 m, got {v!r}"
            )
        if self.physics.timestep_s * self.rate_hz > 1 / 2:
            raise SettingsError("rate_hz is too high for the ball timestep")

    def to_dict(self) -> dict:
        return {
            "mode": self.mode,
            "points": self.points,
            "n_games": self.n_games,
            "seed": self.seed,
            "players": [vars(p) | {"skill_weights": list(p.skill_weights)} for p in self.players],
            "shots": [
                {"skill": s.skill, "target": list(s.target_xy), "player": s.player}
                | ({"speed": s.speed} if s.speed else {})
                | ({"arc_m": s.arc_m} if s.arc_m else {})
                | ({"hit": s.hit} if s.hit is not None else {})
                | ({"spin": s.spin} if s.spin else {})
                for s in self.shots
            ],
            "first_server": self.first_server,
            "rate_hz": self.rate_hz,
            "max_rally_s": self.max_rally_s,
            "between_points_s": self.between_points_s,
            "serve_depth_m": self.serve_depth_m,
            "serve_y_m": self.serve_y_m,
            "toss_height_m": self.toss_height_m,
            "physics": vars(self.physics),
        }


def load_shots(path: str | Path) -> tuple[Shot, ...]:
    """Read a shot list: JSON `{"shots": [{"skill": ..., "target": [x, y], "player": 0|1|null}, ...]}`, each
    optionally with "speed" (slow, medium, fast), "arc_m" (metres over the net), "hit" (the rally's hit
    it is played at, from 2: the return of serve) and "spin" (top, back, side)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise SettingsError(f"shots file {str(path)!r} does not exist") from None
    except json.JSONDecodeError as e:
        raise SettingsError(f"shots file {str(path)!r} is not valid JSON: {e}") from None
    items = data.get("shots") if isinstance(data, dict) else None
    if not isinstance(items, list):
        raise SettingsError(f"shots file {str(path)!r}: expected an object with a list under 'shots'")
    shots = []
    for i, item in enumerate(items):
        if not isinstance(item, dict) or "skill" not in item or "target" not in item:
            raise SettingsError(f"shots[{i}]: each shot needs 'skill' and 'target'")
        target = item["target"]
        if not (
            isinstance(target, list) and len(target) == 2 and all(isinstance(v, int | float) for v in target)
        ):
            raise SettingsError(f"shots[{i}].target must be [x, y] in metres, got {target!r}")
        arc = item.get("arc_m", 0.0)
        if isinstance(arc, bool) or not isinstance(arc, int | float):
            raise SettingsError(f"shots[{i}].arc_m must be a number of metres, got {arc!r}")
        shot = Shot(str(item["skill"]), (float(target[0]), float(target[1])), item.get("player"),
                    str(item.get("speed", "")), float(arc), item.get("hit"), str(item.get("spin", "")))  # fmt: skip
        _check_shot(shot, f"shots[{i}]")
        shots.append(shot)
    return tuple(shots)
