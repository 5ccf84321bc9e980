"""A bandit learner's policy as a bundle: the ball-control residual's, and the shared part that the
mixer's uses."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from training.ball_control.learner import BallControlLearner


def export_bandit(learner: BallControlLearner, path: str | Path, tracker_path: str | Path, command: str,
                  commit: str, kind: str, **manifest_extra) -> Path:  # fmt: skip
    """A bandit learner's policy as a `kind` bundle, tied to the tracker it was trained with (its sha256)."""
    import hashlib

    from training.export import export_actor

    manifest = {
        "name": kind,
        "kind": kind,
        "skill": None,
        "control_hz": 30.0,
        **manifest_extra,
        "tracker_sha256": hashlib.sha256(Path(tracker_path).read_bytes()).hexdigest(),
        "provenance": {
            "command": command,
            "config": asdict(learner.config),
            "commit": commit,
            "balls": learner.balls,
            "wall_clock_s": learner.wall_s,
            "tracker": str(tracker_path),
        },
    }
    return export_actor(
        path, learner.policy, learner.normalizer, learner.context_spec, learner.action_spec, manifest
    )


def export_ball_control(
    learner: BallControlLearner, path: str | Path, tracker_path: str | Path, command: str, commit: str
) -> Path:
    """The learned residual as a `ball_control` bundle."""
    return export_bandit(learner, path, tracker_path, command, commit, "ball_control",
                         residual_scale=[0.15, 0.15, 0.2, 0.08])  # fmt: skip
