"""`python -m training ball-control` and `mixer`: the one-decision-per-ball learners (PPO as a contextual
bandit in the drill) on top of a tracker, trained or resumed, and exported as bundles."""

from __future__ import annotations

from pathlib import Path

from training.commands.common import apply_overrides
from training.provenance import git_commit, launch_command


def train_bandit(
    balls: int, tracker: Path, out: Path, seed: int, learner_cls, config_cls, export, bundle: str, **extra
) -> dict:
    """Train (or, with balls=0, just export) a one-decision-per-ball learner on top of `tracker`."""
    from dataclasses import replace

    from sim_backend.skill.loaders import load_controller
    from training.rl.checkpoint import saved_config

    config = config_cls(**{"seed": seed, "balls_per_update": min(512, max(balls, 32)), **extra})
    saved = saved_config(out / "checkpoint.pt")
    if saved is not None:
        # A run resumes (or is exported) with the settings it was started with, and only with those.
        for k, v in extra.items():
            started = saved.get(k, getattr(config_cls(), k))
            same_file = isinstance(v, str) and v and started and Path(started).resolve() == Path(v).resolve()
            if started != v and not same_file:
                raise SystemExit(
                    f"error: {out} was started with {k}={started!r}, not {v!r}; use another --out"
                )
        config = config_cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in saved.items()})
    learner = learner_cls(load_controller(tracker), config, out)
    history = []
    if balls > learner.balls:
        learner.config = replace(learner.config, total_balls=balls)
        history = learner.train()
    path = export(learner, out / bundle, tracker, launch_command(), git_commit())
    last = history[-1] if history else {}
    return {"bundle": str(path), "balls": learner.balls, "reward": last.get("reward")}


def ball_control(balls: int, tracker: Path, out: Path, seed: int, settings: list[str] = ()) -> dict:
    """Train (or, with balls=0, just export) the ball-control residual of `tracker`; bundle in `out`.
    `settings`: `key=value` BallControlConfig settings (a resumed run must be given the same)."""
    from dataclasses import asdict

    from training.ball_control.config import BallControlConfig
    from training.ball_control.export import export_ball_control
    from training.ball_control.learner import BallControlLearner

    default = BallControlConfig()
    changed = asdict(apply_overrides(list(settings), default))
    extra = {
        k: v for k, v in changed.items() if v != getattr(default, k) and k not in ("seed", "total_balls")
    }
    return train_bandit(balls, tracker, out, seed, BallControlLearner, BallControlConfig, export_ball_control,
                        "ball_control.npz", **extra)  # fmt: skip


def mixer(balls: int, tracker: Path, out: Path, seed: int, ball_control: Path | None = None) -> dict:
    """Train (or, with balls=0, just export) the mixer on top of `tracker` and the ball-control residual
    `ball_control` (None: the analytic ball control alone); bundle in `out`."""
    from sim_backend.skill.bundle import BundleError
    from sim_backend.skill.loaders import load_ball_control
    from training.mixer.config import MixerConfig
    from training.mixer.export import export_mixer
    from training.mixer.learner import MixerLearner

    residual = ""
    if ball_control is not None:
        if not ball_control.exists():
            raise BundleError(f"{ball_control}: no ball-control bundle there")
        if load_ball_control(tracker, ball_control) is None:
            raise BundleError(f"{ball_control}: a ball control trained with another tracker than {tracker}")
        residual = str(ball_control)
    return train_bandit(balls, tracker, out, seed, MixerLearner, MixerConfig, export_mixer, "mixer.npz",
                        ball_control=residual)  # fmt: skip
