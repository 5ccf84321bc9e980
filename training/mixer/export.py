"""The mixer's policy as a `mixer` bundle."""

from __future__ import annotations

import hashlib
from pathlib import Path

from sim_backend.skill.mixer import MIXER_GROUPS
from training.ball_control.export import export_bandit
from training.mixer.learner import MixerLearner


def export_mixer(learner: MixerLearner, path, tracker_path, command: str, commit: str) -> Path:
    """The mixer as a `mixer` bundle, tied to the tracker and the ball-control residual it was trained
    with (their sha256; None: no residual)."""
    residual = learner.config.ball_control
    sha = hashlib.sha256(Path(residual).read_bytes()).hexdigest() if residual else None
    return export_bandit(learner, path, tracker_path, command, commit, "mixer", groups=list(MIXER_GROUPS),
                         ball_control_sha256=sha)  # fmt: skip
