"""Every strategy by name: its label and description (the add-on's menu) and how to build it; a path to a
strategy bundle (.npz) names a learned strategy too."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from sim_backend.strategy.base import MatchContext, Strategy
from sim_backend.strategy.human_like import HumanLikePlay
from sim_backend.strategy.random_play import RandomPlay
from sim_backend.strategy.shot_list import ShotListPlay

PRESET_DIR = Path(__file__).resolve().parents[2] / "presets" / "controllers"


def _bundle(name: str) -> Path:
    return PRESET_DIR / f"strategy_{name}.npz"


def _learned(name: str) -> Callable[..., Strategy]:
    def build(player: int, context: MatchContext, style=None) -> Strategy:
        from sim_backend.strategy.cvae import CvaePlay

        return CvaePlay(player, context, _bundle(name), style)

    return build


@dataclass(frozen=True)
class StrategyInfo:
    name: str
    label: str
    description: str
    build: Callable[..., Strategy]  # (player, context) or, for a learned one, (player, context, style)
    bundle: Path | None = None  # a learned strategy's shipped bundle


STRATEGIES: dict[str, StrategyInfo] = {
    info.name: info
    for info in (
        StrategyInfo(
            "shots",
            "Shot list",
            "Play this player's directed shots in order, then choose targets at random",
            ShotListPlay,
        ),
        StrategyInfo(
            "random",
            "Random",
            "Aim every return at a random point of the opponent's half (the shot list is ignored)",
            RandomPlay,
        ),
        StrategyInfo(
            "human-like",
            "Human-like",
            "Strokes and landing zones drawn from elite players' match statistics",
            HumanLikePlay,
        ),
        StrategyInfo(
            "competitive",
            "Learned competitive",
            "A learned policy (CVAE, iterative behaviour cloning) that plays to win the point; learned with "
            "floating players: with two humanoids it wins 0.50 of its points against random play (0.56 against "
            "the human-like opponent), no better than random play itself",
            _learned("competitive"),
            _bundle("competitive"),
        ),
        StrategyInfo(
            "cooperative",
            "Learned cooperative",
            "A learned policy (CVAE, iterative behaviour cloning) that keeps the rally going; learned with "
            "floating players: with humanoids, Random (or a shot list's random targets) keeps rallies far longer (22 "
            "returns against 6)",
            _learned("cooperative"),
            _bundle("cooperative"),
        ),
    )
}
DEFAULT_STRATEGY = "shots"


def is_bundle_path(name: str) -> bool:
    return name.endswith(".npz")


def strategy_problem(name: str) -> str | None:
    """What is wrong with a strategy name (unknown, or a bundle that is missing or broken); None if usable."""
    if not isinstance(name, str):
        return f"a strategy is a name or a bundle path, got {name!r}"
    if is_bundle_path(name):
        from sim_backend.strategy.cvae import BundleError, Decoder

        try:
            Decoder(Path(name))
        except BundleError as e:
            return str(e)
        return None
    if name not in STRATEGIES:
        return f"unknown strategy {name!r}; known: {', '.join(STRATEGIES)} (or a strategy bundle's .npz path)"
    bundle = STRATEGIES[name].bundle
    if bundle is not None and not bundle.exists():
        return f"the {name} strategy's bundle {bundle} is not installed"
    return None


def check_strategy(name: str) -> str:
    """The name if it is a usable strategy; a ValueError naming the known ones otherwise."""
    problem = strategy_problem(name)
    if problem is not None:
        raise ValueError(problem)
    return name


def build_strategy(name: str, player: int, context: MatchContext, style=None) -> Strategy:
    """The strategy `name` (or the bundle at that path) for `player` in a match; `style`: a learned
    strategy's sampling knobs (sim_backend.strategy.cvae.Style; the others have none)."""
    check_strategy(name)
    if is_bundle_path(name):
        from sim_backend.strategy.cvae import CvaePlay

        return CvaePlay(player, context, Path(name), style)
    info = STRATEGIES[name]
    return info.build(player, context, style) if info.bundle is not None else info.build(player, context)
