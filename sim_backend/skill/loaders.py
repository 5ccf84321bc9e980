"""The humanoid's shipped controller bundles and how they are found: the tracker, the learned ball-control
residual and the mixer, each of the last two tied to the tracker it was trained with."""

from __future__ import annotations

import hashlib
from pathlib import Path

from sim_backend.skill.ball_control import BALL_CONTEXT
from sim_backend.skill.bundle import BundleError, Policy, Spec, load_bundle
from sim_backend.skill.mixer import MIXER_CONTEXT
from sim_backend.skill.reference import REPO

DEFAULT_CONTROLLER = REPO / "presets" / "controllers" / "tracker.npz"
DEFAULT_BALL_CONTROL = REPO / "presets" / "controllers" / "ball_control.npz"
DEFAULT_MIXER = REPO / "presets" / "controllers" / "mixer.npz"


def load_controller(path: str | Path | None) -> Policy:
    """The tracking bundle for humanoids: `path`, or the shipped default."""
    path = Path(path) if path else DEFAULT_CONTROLLER
    if not path.exists():
        raise BundleError(f"{path}: no controller bundle there (the shipped one is {DEFAULT_CONTROLLER})")
    policy = load_bundle(path)
    if policy.kind != "imitation":
        raise BundleError(
            f"{path}: a {policy.kind!r} bundle; a humanoid player needs a tracking ('imitation') bundle"
        )
    return policy


def load_mixer(
    tracker_path: str | Path | None,
    path: str | Path = DEFAULT_MIXER,
    ball_control_path: str | Path = DEFAULT_BALL_CONTROL,
) -> Policy | None:
    """The mixer trained with this tracker and with the residual the player gets (`load_ball_control`
    of `ball_control_path`), or None (the commanded skill alone). A mixer from before the residual's
    sha256 was recorded is taken with any residual."""

    policy = _load_tied(tracker_path, path, "mixer", MIXER_CONTEXT, "the mixer")
    if policy is None or "ball_control_sha256" not in policy.manifest:
        return policy
    residual = Path(ball_control_path)
    have = (
        hashlib.sha256(residual.read_bytes()).hexdigest()
        if residual.exists() and load_ball_control(tracker_path, residual) is not None
        else None
    )
    return policy if policy.manifest["ball_control_sha256"] == have else None


def load_ball_control(
    tracker_path: str | Path | None, path: str | Path = DEFAULT_BALL_CONTROL
) -> Policy | None:
    """The learned ball-control residual trained with this tracker, or None (analytic ball control only).

    A residual learned on one tracker's errors is wrong for another: the bundle records the sha256 of
    the tracker it was trained with, and only that tracker gets it.
    """
    return _load_tied(tracker_path, path, "ball_control", BALL_CONTEXT, "the ball control")


def _load_tied(tracker_path, path, kind: str, spec: Spec, who: str) -> Policy | None:
    """A bundle of `kind` trained on top of one tracker: None when absent or tied to another tracker."""

    path = Path(path)
    if not path.exists():
        return None
    policy = load_bundle(path)
    if policy.kind != kind:
        raise BundleError(f"{path}: a {policy.kind!r} bundle where a {kind!r} one belongs")
    policy.check_observation(spec, who=who)
    tracker = Path(tracker_path) if tracker_path else DEFAULT_CONTROLLER
    if hashlib.sha256(tracker.read_bytes()).hexdigest() != policy.manifest.get("tracker_sha256"):
        return None
    return policy
