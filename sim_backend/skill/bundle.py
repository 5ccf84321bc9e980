"""Controller bundles: exported policies that sim_backend runs with numpy alone.

A bundle is one `.npz` holding a JSON `manifest` (format version, kind, skill, observation and action
specs, control rate, network layout, provenance), the observation normaliser (`obs_mean`, `obs_std`,
`obs_clip`) and the MLP's layers (`w{i}` (out, in), `b{i}` (out,), float16 or float32). The policy
is deterministic at run time: normalise, clip, the MLP with its hidden activation, then the output
transform (none, tanh, or unit-sphere normalisation for latents). A bundle records the skill table it
was made with (`manifest["skills"]`; bundles from before that record are taken as made with today's).
Loading checks everything and names what is wrong; `Policy.check_observation` refuses a player whose observation layout differs.
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim_backend.io.atomic import atomic_write
from sim_backend.skill.catalog import SKILLS

BUNDLE_VERSION = 1
KINDS = ("imitation", "ball_control", "mixer", "strategy", "test")
ACTIVATIONS = ("relu", "elu", "tanh")
OUTPUTS = ("identity", "tanh", "unit_sphere")


class BundleError(ValueError):
    """A bundle is missing, corrupt, of another version, or doesn't fit the player; the message says which."""


@dataclass(frozen=True)
class Segment:
    """A named slice of an observation or action vector."""

    name: str
    size: int


@dataclass(frozen=True)
class Spec:
    """The layout of an observation or action vector, as named segments."""

    segments: tuple[Segment, ...]

    @property
    def size(self) -> int:
        return sum(s.size for s in self.segments)

    def to_json(self) -> list[dict[str, Any]]:
        return [{"name": s.name, "size": s.size} for s in self.segments]

    @staticmethod
    def from_json(data: Any, where: str) -> Spec:
        if not isinstance(data, list) or not data:
            raise BundleError(f"{where}: expected a non-empty list of {{name, size}} segments")
        out = []
        for i, seg in enumerate(data):
            if not (
                isinstance(seg, dict)
                and isinstance(seg.get("name"), str)
                and isinstance(seg.get("size"), int)
            ):
                raise BundleError(f"{where}[{i}]: expected {{'name': str, 'size': int}}, got {seg!r}")
            if seg["size"] < 1:
                raise BundleError(f"{where}[{i}] ({seg['name']}): size must be positive, got {seg['size']}")
            out.append(Segment(seg["name"], seg["size"]))
        return Spec(tuple(out))


def _activation(name: str, x: np.ndarray) -> np.ndarray:
    if name == "relu":
        return np.maximum(x, 0.0)
    if name == "elu":
        return np.where(x > 0, x, np.expm1(np.minimum(x, 0.0)))
    return np.tanh(x)


class Policy:
    """A loaded bundle: `act(obs)` maps (n, obs_size) observations to (n, action_size) actions."""

    def __init__(
        self,
        manifest: dict[str, Any],
        obs_mean: np.ndarray,
        obs_std: np.ndarray,
        obs_clip: float,
        weights: list[np.ndarray],
        biases: list[np.ndarray],
    ) -> None:
        self.manifest = manifest
        self.obs_spec = Spec.from_json(manifest.get("obs_spec"), "manifest.obs_spec")
        self.action_spec = Spec.from_json(manifest.get("action_spec"), "manifest.action_spec")
        self.activation = manifest.get("activation")
        self.output = manifest.get("output")
        self.obs_mean = np.asarray(obs_mean, np.float64)
        self.obs_std = np.asarray(obs_std, np.float64)
        self.obs_clip = float(obs_clip)
        # Computation in float64 from the stored (possibly float16) numbers: torch in float64 agrees to 1e-12.
        self.weights = [np.asarray(w, np.float64) for w in weights]
        self.biases = [np.asarray(b, np.float64) for b in biases]
        self._validate()

    @property
    def kind(self) -> str:
        return self.manifest["kind"]

    @property
    def skill(self) -> str | None:
        return self.manifest.get("skill")

    @property
    def control_hz(self) -> float:
        return float(self.manifest["control_hz"])

    def _validate(self) -> None:
        m = self.manifest
        if m.get("kind") not in KINDS:
            raise BundleError(f"manifest.kind: unknown kind {m.get('kind')!r}; known: {', '.join(KINDS)}")
        if self.activation not in ACTIVATIONS:
            raise BundleError(
                f"manifest.activation: unknown {self.activation!r}; known: {', '.join(ACTIVATIONS)}"
            )
        if self.output not in OUTPUTS:
            raise BundleError(f"manifest.output: unknown {self.output!r}; known: {', '.join(OUTPUTS)}")
        hz = m.get("control_hz")
        if not (isinstance(hz, int | float) and np.isfinite(hz) and hz > 0):
            raise BundleError(f"manifest.control_hz must be a positive number, got {hz!r}")
        n_obs = self.obs_spec.size
        for name, arr in (("obs_mean", self.obs_mean), ("obs_std", self.obs_std)):
            if arr.shape != (n_obs,):
                raise BundleError(f"{name}: shape {arr.shape}, expected ({n_obs},) from manifest.obs_spec")
            if not np.all(np.isfinite(arr)):
                raise BundleError(f"{name}: holds non-finite values")
        if np.any(self.obs_std <= 0):
            raise BundleError("obs_std: every entry must be positive")
        if not (np.isfinite(self.obs_clip) and self.obs_clip > 0):
            raise BundleError(f"obs_clip must be positive, got {self.obs_clip}")
        if not self.weights or len(self.weights) != len(self.biases):
            raise BundleError(f"layers: {len(self.weights)} weight and {len(self.biases)} bias arrays")
        width = n_obs
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            if w.ndim != 2 or w.shape[1] != width:
                raise BundleError(f"w{i}: shape {w.shape}, expected (out, {width})")
            if b.shape != (w.shape[0],):
                raise BundleError(f"b{i}: shape {b.shape}, expected ({w.shape[0]},)")
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
                raise BundleError(f"layer {i}: holds non-finite values")
            width = w.shape[0]
        if width != self.action_spec.size:
            raise BundleError(
                f"last layer gives {width} outputs, manifest.action_spec needs {self.action_spec.size}"
            )

    def check_observation(self, spec: Spec, who: str = "the player") -> None:
        """Refuse to drive `who` if its observation layout differs from the one this bundle was trained on."""
        if spec != self.obs_spec:
            raise BundleError(
                f"bundle {self.manifest.get('name', '?')!r} expects observations {self.obs_spec.to_json()} "
                f"but {who} provides {spec.to_json()}"
            )

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions (n, action_size) for observations (n, obs_size)."""
        x = np.asarray(obs, np.float64)
        if x.ndim != 2 or x.shape[1] != self.obs_spec.size:
            raise BundleError(f"observations of shape {x.shape}, expected (n, {self.obs_spec.size})")
        x = np.clip((x - self.obs_mean) / self.obs_std, -self.obs_clip, self.obs_clip)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = x @ w.T + b
            if i < last:
                x = _activation(self.activation, x)
        if self.output == "tanh":
            return np.tanh(x)
        if self.output == "unit_sphere":
            return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)
        return x


def save_bundle(
    path: str | os.PathLike[str],
    manifest: dict[str, Any],
    obs_mean: np.ndarray,
    obs_std: np.ndarray,
    obs_clip: float,
    weights: list[np.ndarray],
    biases: list[np.ndarray],
    dtype: type = np.float16,
) -> Path:
    """Validate and write a bundle atomically; weights are stored as `dtype` (float16 keeps presets small)."""
    # The skill table the bundle was made with: its one-hot segments follow that order.
    manifest = {"skills": list(SKILLS), **manifest, "format_version": BUNDLE_VERSION}
    stored_w = [np.asarray(w, dtype) for w in weights]
    stored_b = [np.asarray(b, dtype) for b in biases]
    Policy(manifest, obs_mean, obs_std, obs_clip, stored_w, stored_b)  # validates
    arrays: dict[str, np.ndarray] = {
        "manifest": np.array(json.dumps(manifest)),
        "obs_mean": np.asarray(obs_mean, np.float32),
        "obs_std": np.asarray(obs_std, np.float32),
        "obs_clip": np.array(float(obs_clip)),
    }
    for i, (w, b) in enumerate(zip(stored_w, stored_b, strict=True)):
        arrays[f"w{i}"], arrays[f"b{i}"] = w, b
    path = Path(path)
    with atomic_write(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)
    return path


def load_bundle(path: str | os.PathLike[str], skill: str | None = None) -> Policy:
    """Load and check a bundle; with `skill`, also check it is that skill's bundle."""
    path = Path(path)
    if not path.is_file():
        raise BundleError(f"{path}: no such bundle")
    try:
        with np.load(path, allow_pickle=False) as npz:
            files = set(npz.files)
            for key in ("manifest", "obs_mean", "obs_std", "obs_clip", "w0", "b0"):
                if key not in files:
                    raise BundleError(f"{path}: missing {key!r}")
            manifest = json.loads(str(npz["manifest"][()]))
            if not isinstance(manifest, dict):
                raise BundleError(f"{path}: manifest is not a JSON object")
            version = manifest.get("format_version")
            if version != BUNDLE_VERSION:
                raise BundleError(
                    f"{path}: bundle format version {version!r}, this sim_backend reads {BUNDLE_VERSION}"
                )
            n_layers = sum(1 for f in files if f.startswith("w") and f[1:].isdigit())
            weights = [npz[f"w{i}"] for i in range(n_layers)]
            biases = [npz[f"b{i}"] for i in range(n_layers)]
            policy = Policy(
                manifest, npz["obs_mean"], npz["obs_std"], float(npz["obs_clip"]), weights, biases
            )
    except BundleError:
        raise
    except (zipfile.BadZipFile, OSError, ValueError, KeyError, json.JSONDecodeError) as e:
        raise BundleError(f"{path}: not a readable bundle ({e})") from e
    recorded = manifest.get("skills")
    if recorded is not None and list(recorded) != list(SKILLS):
        raise BundleError(
            f"{path}: made for the skills {', '.join(map(str, recorded))}; this sim_backend plays "
            f"{', '.join(SKILLS)} (a skill one-hot means another skill in each): retrain or re-export it"
        )
    if skill is not None and policy.skill != skill:
        raise BundleError(f"{path}: bundle is for skill {policy.skill!r}, not {skill!r}")
    return policy
