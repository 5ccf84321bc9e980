"""Recordings of a simulated match: a versioned, validated `.npz` archive (see docs/recording.md).

Only numpy and the standard library are imported here, so readers such as the Blender add-on can load
recordings without MuJoCo installed.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import zipfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

import sim_backend
from sim_backend.io.atomic import atomic_write
from sim_backend.world.dimensions import BALL, FLOOR, NET, PADDLE, TABLE

FORMAT_VERSION = 1
MIN_RATE_HZ = 120.0

PLAYER_KINDS = ("floating", "humanoid", "person")
# As humanoid.HANDEDNESS, repeated so that reading recordings never imports MuJoCo.
HANDEDNESS = ("right", "left")
EVENT_KINDS = ("serve", "hit", "bounce", "net", "floor", "fault", "let", "point", "void")

# Relative tolerance on each time step against 1 / rate_hz: catches dropped or duplicated frames
# while allowing the rounding of t0 + k * dt.
_RATE_RTOL = 1e-3
# Orientations go straight into renderers (USD orient ops), so they must be unit quaternions.
_QUAT_NORM_TOL = 1e-3

_META_KEYS = ("format_version", "rate_hz", "arena", "players", "seed", "settings", "versions", "created_utc")
_ARENA_KEYS = ("table", "net", "ball", "paddle")
_PLAYER_KEYS = ("kind", "handedness", "height_m", "body_names", "joint_names")
_VERSION_KEYS = ("sim_backend", "mujoco", "numpy")

# Array fields in file order, with their trailing dims (the leading (T,), (P, T) or (P, T, B) are checked
# separately).
_BALL_ARRAYS = {"ball_pos": 3, "ball_vel": 3, "ball_quat": 4, "ball_spin": 3}
_PADDLE_ARRAYS = {"paddle_pos": 3, "paddle_quat": 4, "paddle_vel": 3}
_BODY_ARRAYS = {"body_pos": 3, "body_quat": 4}
_ARRAY_FIELDS = ("time", *_BALL_ARRAYS, *_PADDLE_ARRAYS, *_BODY_ARRAYS)


class RecordingError(ValueError):
    """A recording (in memory or on disk) breaks the format; the message names the field."""


@dataclass(frozen=True)
class PlayerInfo:
    """What a recording's meta says about one player (body/joint names as in the MuJoCo model)."""

    kind: str
    handedness: str
    height_m: float
    body_names: tuple[str, ...] = ()
    joint_names: tuple[str, ...] = ()


def make_meta(
    rate_hz: float,
    players: Sequence[PlayerInfo],
    *,
    seed: int | None,
    settings: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Meta for a new recording: the arena from dimensions.py, library versions and a UTC timestamp."""
    # Imported here so that reading recordings never needs MuJoCo.
    import mujoco

    return {
        "format_version": FORMAT_VERSION,
        "rate_hz": float(rate_hz),
        "arena": {
            "table": dataclasses.asdict(TABLE),
            "net": dataclasses.asdict(NET),
            "ball": dataclasses.asdict(BALL),
            "paddle": dataclasses.asdict(PADDLE),
            "floor": dataclasses.asdict(FLOOR),
        },
        "players": [
            {**dataclasses.asdict(p), "body_names": list(p.body_names), "joint_names": list(p.joint_names)}
            for p in players
        ],
        "seed": seed,
        "settings": dict(settings or {}),
        "versions": {
            "sim_backend": sim_backend.__version__,
            "mujoco": mujoco.__version__,
            "numpy": np.__version__,
        },
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def _as_float_array(name: str, value: Any) -> np.ndarray:
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise RecordingError(f"{name}: not convertible to a float64 array ({e})") from e


@dataclass(eq=False)
class Recording:
    """One recorded match: P players, T frames at meta['rate_hz'], B bodies per player (padded)."""

    time: np.ndarray  # (T,) s
    ball_pos: np.ndarray  # (T, 3) m
    ball_vel: np.ndarray  # (T, 3) m/s
    ball_quat: np.ndarray  # (T, 4) w, x, y, z
    ball_spin: np.ndarray  # (T, 3) rad/s, world frame
    paddle_pos: np.ndarray  # (P, T, 3) m, paddle frame origin (blade centre)
    paddle_quat: np.ndarray  # (P, T, 4)
    paddle_vel: np.ndarray  # (P, T, 3) m/s
    body_pos: np.ndarray  # (P, T, B, 3) m
    body_quat: np.ndarray  # (P, T, B, 4)
    qpos: list[np.ndarray]  # P arrays of (T, nq_i)
    events: list[dict[str, Any]] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in _ARRAY_FIELDS:
            setattr(self, name, _as_float_array(name, getattr(self, name)))
        self.qpos = [_as_float_array(f"qpos_{i}", q) for i, q in enumerate(self.qpos)]

    @property
    def n_frames(self) -> int:
        return int(self.time.shape[0])

    @property
    def n_players(self) -> int:
        return int(self.paddle_pos.shape[0])

    @property
    def rate_hz(self) -> float:
        return float(self.meta["rate_hz"])

    @property
    def duration_s(self) -> float:
        """Time from the first frame to the last."""
        return float(self.time[-1] - self.time[0])

    def events_of(self, kind: str) -> list[dict[str, Any]]:
        """The events of one kind, in time order."""
        if kind not in EVENT_KINDS:
            raise ValueError(f"unknown event kind {kind!r}; expected one of {EVENT_KINDS}")
        return [e for e in self.events if e["kind"] == kind]

    def validate(self) -> None:
        """Raise RecordingError naming the first field that breaks the format."""
        _validate_meta(self.meta)
        players = self.meta["players"]
        n_players = len(players)
        rate_hz = float(self.meta["rate_hz"])

        if self.time.ndim != 1 or self.time.shape[0] < 1:
            raise RecordingError(f"time: shape {self.time.shape}, expected (T,) with T >= 1")
        n_frames = self.time.shape[0]
        _check_finite("time", self.time)
        steps = np.diff(self.time)
        if (bad := np.flatnonzero(steps <= 0)).size:
            i = int(bad[0])
            before, after = float(self.time[i]), float(self.time[i + 1])
            raise RecordingError(f"time: not strictly increasing at index {i + 1} ({before!r} -> {after!r})")
        dt = 1.0 / rate_hz
        if (bad := np.flatnonzero(np.abs(steps - dt) > _RATE_RTOL * dt)).size:
            i = int(bad[0])
            raise RecordingError(
                f"time: step {float(steps[i])!r} s at index {i + 1} is not 1 / meta.rate_hz ({rate_hz:g} Hz)"
            )

        n_bodies = self.body_pos.shape[2] if self.body_pos.ndim == 4 else -1
        most_bodies = max((len(p["body_names"]) for p in players), default=0)
        if n_bodies != most_bodies:
            raise RecordingError(
                f"body_pos: shape {self.body_pos.shape}, expected (P, T, B, 3) with B = {most_bodies}, "
                "the longest meta.players[i].body_names"
            )
        expected = {name: (n_frames, d) for name, d in _BALL_ARRAYS.items()}
        expected |= {name: (n_players, n_frames, d) for name, d in _PADDLE_ARRAYS.items()}
        expected |= {name: (n_players, n_frames, n_bodies, d) for name, d in _BODY_ARRAYS.items()}
        for name, shape in expected.items():
            value = getattr(self, name)
            if value.shape != shape:
                raise RecordingError(
                    f"{name}: shape {value.shape}, expected {shape} "
                    f"(T = {n_frames} frames, P = {n_players} players, B = {n_bodies} bodies)"
                )
            _check_finite(name, value)
        for name in ("ball_quat", "paddle_quat", "body_quat"):
            _check_unit_quats(name, getattr(self, name))

        if len(self.qpos) != n_players:
            raise RecordingError(f"qpos: {len(self.qpos)} arrays, expected one per player ({n_players})")
        for i, q in enumerate(self.qpos):
            if q.ndim != 2 or q.shape[0] != n_frames:
                raise RecordingError(f"qpos_{i}: shape {q.shape}, expected ({n_frames}, nq)")
            _check_finite(f"qpos_{i}", q)

        _validate_events(self.events, n_players, (float(self.time[0]) - dt, float(self.time[-1]) + dt))
        for name in ("meta", "events"):
            try:
                _to_json(getattr(self, name))
            except (TypeError, ValueError) as e:
                raise RecordingError(f"{name}: not JSON-serialisable ({e})") from e


def _check_finite(name: str, value: np.ndarray) -> None:
    if (bad := np.argwhere(~np.isfinite(value))).size:
        raise RecordingError(
            f"{name}: non-finite value {float(value[tuple(bad[0])])!r} at index {tuple(bad[0].tolist())}"
        )


def _check_unit_quats(name: str, value: np.ndarray) -> None:
    norms = np.linalg.norm(value, axis=-1)
    if (bad := np.argwhere(np.abs(norms - 1.0) > _QUAT_NORM_TOL)).size:
        index = tuple(bad[0].tolist())
        raise RecordingError(f"{name}: quaternion at index {index} has norm {norms[index]:.6g}, expected 1")


def _is_int(x: Any) -> bool:
    return isinstance(x, int | np.integer) and not isinstance(x, bool)


def _is_number(x: Any) -> bool:
    return (
        isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool) and math.isfinite(x)
    )


def _require_keys(where: str, d: Any, keys: Sequence[str]) -> None:
    if not isinstance(d, Mapping):
        raise RecordingError(f"{where}: expected a dict, got {type(d).__name__}")
    if missing := [k for k in keys if k not in d]:
        raise RecordingError(f"{where}: missing {', '.join(map(repr, missing))}")


def _check_version(version: Any) -> None:
    if _is_int(version) and version > FORMAT_VERSION:
        raise RecordingError(
            f"meta.format_version: the file has format version {version}, newer than the supported version "
            f"{FORMAT_VERSION}; update sim_backend to read it"
        )
    if not _is_int(version) or version != FORMAT_VERSION:
        raise RecordingError(
            f"meta.format_version: unknown format version {version!r}; this sim_backend reads version "
            f"{FORMAT_VERSION}"
        )


def _validate_meta(meta: Any) -> None:
    _require_keys("meta", meta, ("format_version",))
    _check_version(meta["format_version"])
    _require_keys("meta", meta, _META_KEYS)
    rate = meta["rate_hz"]
    if not _is_number(rate) or rate < MIN_RATE_HZ:
        raise RecordingError(f"meta.rate_hz: {rate!r}, expected a number >= {MIN_RATE_HZ:g}")
    _require_keys("meta.arena", meta["arena"], _ARENA_KEYS)
    for key in _ARENA_KEYS:
        _require_keys(f"meta.arena.{key}", meta["arena"][key], ())
    if not isinstance(meta["players"], list):
        raise RecordingError(f"meta.players: expected a list, got {type(meta['players']).__name__}")
    for i, p in enumerate(meta["players"]):
        where = f"meta.players[{i}]"
        _require_keys(where, p, _PLAYER_KEYS)
        if p["kind"] not in PLAYER_KINDS:
            raise RecordingError(f"{where}.kind: {p['kind']!r}, expected one of {PLAYER_KINDS}")
        if p["handedness"] not in HANDEDNESS:
            raise RecordingError(f"{where}.handedness: {p['handedness']!r}, expected one of {HANDEDNESS}")
        if not _is_number(p["height_m"]) or p["height_m"] < 0:
            raise RecordingError(f"{where}.height_m: {p['height_m']!r}, expected a non-negative number")
        for key in ("body_names", "joint_names"):
            names = p[key]
            if not isinstance(names, list | tuple) or not all(isinstance(n, str) for n in names):
                raise RecordingError(f"{where}.{key}: expected a list of strings")
    if meta["seed"] is not None and not _is_int(meta["seed"]):
        raise RecordingError(f"meta.seed: {meta['seed']!r}, expected an integer or null")
    _require_keys("meta.settings", meta["settings"], ())
    _require_keys("meta.versions", meta["versions"], _VERSION_KEYS)
    if not isinstance(meta["created_utc"], str):
        raise RecordingError("meta.created_utc: expected an ISO 8601 string")


def _vector(n: int, allow_none: bool = False) -> Callable[[Any], bool]:
    def check(x: Any) -> bool:
        if x is None:
            return allow_none
        return isinstance(x, list | tuple | np.ndarray) and len(x) == n and all(_is_number(v) for v in x)

    return check


def _pair_of_counts(x: Any) -> bool:
    return isinstance(x, list | tuple) and len(x) == 2 and all(_is_int(v) and v >= 0 for v in x)


# Checks of each event field by name; "player" and "winner" are range-checked against P separately.
_FIELD_CHECKS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "player": (_is_int, "a player index"),
    "winner": (_is_int, "a player index"),
    "side": (lambda x: _is_int(x) and x in (0, 1), "0 or 1"),
    "pos": (_vector(3), "3 finite numbers"),
    "vel_in": (_vector(3), "3 finite numbers"),
    "vel_out": (_vector(3), "3 finite numbers"),
    "target": (_vector(2, allow_none=True), "2 finite numbers or null"),
    "skill": (lambda x: x is None or isinstance(x, str), "a string or null"),
    "reason": (lambda x: isinstance(x, str), "a string"),
    "score": (_pair_of_counts, "2 non-negative integers"),
    "games": (_pair_of_counts, "2 non-negative integers"),
}

EVENT_FIELDS: dict[str, tuple[str, ...]] = {
    "serve": ("player",),
    "hit": ("player", "pos", "vel_in", "vel_out", "target", "skill"),
    "bounce": ("side", "pos"),
    "net": ("pos",),
    "floor": ("pos",),
    "fault": ("player", "reason"),
    "let": (),
    "point": ("winner", "score", "games", "reason"),
    "void": ("reason",),
}


def _validate_events(events: Any, n_players: int, t_range: tuple[float, float]) -> None:
    if not isinstance(events, list):
        raise RecordingError(f"events: expected a list, got {type(events).__name__}")
    last_t = -math.inf
    for i, e in enumerate(events):
        _require_keys(f"events[{i}]", e, ("t", "kind"))
        kind = e["kind"]
        if kind not in EVENT_KINDS:
            raise RecordingError(f"events[{i}].kind: {kind!r}, expected one of {EVENT_KINDS}")
        where = f"events[{i}] ({kind})"
        t = e["t"]
        if not _is_number(t) or not t_range[0] <= t <= t_range[1]:
            raise RecordingError(f"{where}.t: {t!r}, expected seconds within the recording's time span")
        if t < last_t:
            raise RecordingError(f"{where}.t: {t!r} is earlier than the previous event ({last_t!r})")
        last_t = t
        _require_keys(where, e, EVENT_FIELDS[kind])
        for name in EVENT_FIELDS[kind]:
            check, wanted = _FIELD_CHECKS[name]
            if not check(e[name]):
                raise RecordingError(f"{where}.{name}: {e[name]!r}, expected {wanted}")
            if name in ("player", "winner") and not 0 <= e[name] < n_players:
                raise RecordingError(f"{where}.{name}: {e[name]!r}, expected a player index < {n_players}")


def _json_default(x: Any) -> Any:
    # The simulator hands over numpy scalars and arrays; store them as plain JSON numbers and lists.
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"{type(x).__name__} is not JSON-serialisable")


def _to_json(value: Any) -> str:
    return json.dumps(value, default=_json_default, allow_nan=False)


def save_recording(rec: Recording, path: str | os.PathLike[str]) -> Path:
    """Validate `rec` and write it to exactly `path` (no suffix added), atomically. Returns the path."""
    rec.validate()
    path = Path(path)
    arrays: dict[str, np.ndarray] = {name: getattr(rec, name) for name in _ARRAY_FIELDS}
    arrays |= {f"qpos_{i}": q for i, q in enumerate(rec.qpos)}
    arrays["events"] = np.array(_to_json(rec.events))
    arrays["meta"] = np.array(_to_json(rec.meta))

    with atomic_write(path) as tmp, open(tmp, "wb") as f:
        # Given a file object np.savez writes exactly there instead of appending ".npz" to a name.
        np.savez(f, **arrays)
    return path


def _read_member(npz: Any, name: str) -> np.ndarray:
    try:
        return npz[name]
    except KeyError as e:
        raise RecordingError(f"{name}: missing from the archive") from e
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as e:
        raise RecordingError(f"{name}: unreadable ({e})") from e


def _read_json(npz: Any, name: str) -> Any:
    value = _read_member(npz, name)
    if value.ndim != 0 or value.dtype.kind != "U":
        raise RecordingError(
            f"{name}: expected a 0-d unicode array holding JSON, got {value.dtype} {value.shape}"
        )
    try:
        return json.loads(str(value[()]))
    except json.JSONDecodeError as e:
        raise RecordingError(f"{name}: invalid JSON ({e})") from e


def load_recording(path: str | os.PathLike[str]) -> Recording:
    """Read and validate a recording written by save_recording; raises RecordingError on any defect."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such file")
    if not zipfile.is_zipfile(path):
        raise RecordingError(f"{path}: not an .npz (zip) archive, or truncated")
    try:
        npz = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as e:
        raise RecordingError(f"{path}: unreadable archive ({e})") from e
    with npz:
        meta = _read_json(npz, "meta")
        # Check the version before anything else: a newer file may legitimately lack today's keys.
        _require_keys("meta", meta, ("format_version",))
        _check_version(meta["format_version"])
        arrays = {name: _read_member(npz, name) for name in _ARRAY_FIELDS}
        n_players = arrays["paddle_pos"].shape[0] if arrays["paddle_pos"].ndim else 0
        qpos = [_read_member(npz, f"qpos_{i}") for i in range(n_players)]
        events = _read_json(npz, "events")
    rec = Recording(**arrays, qpos=qpos, events=events, meta=meta)
    rec.validate()
    return rec
