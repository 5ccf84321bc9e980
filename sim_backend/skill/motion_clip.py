"""A reference motion clip: one `.npz` per clip (docs/motions.md), validated on save and on load."""

from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sim_backend.skill.clip_format import (
    ARRAYS,
    FLOAT32_ARRAYS,
    FOOTWORK,
    FORMAT_VERSION,
    LABELS,
    MIN_FPS,
    NUM_HINGES,
    ROOT_QPOS,
    paddle_normal,
    write_archive,
)
from sim_backend.world.humanoid import BODY_NAMES, HANDEDNESS, PlayerConfig, joint_names, joint_ranges_rad

# Joint angles may sit on a limit but not past it; this absorbs float round-off only.
LIMIT_TOL_RAD = 1e-6
_QUAT_NORM_TOL = 1e-4
# The contact summary in meta must agree with the per-frame arrays to this (it is a copy of them, and
# the derived arrays are stored as float32).
_CONTACT_TOL = 1e-4
_META_KEYS = ("format_version", "handedness", "height_m", "joint_names", "body_names", "generator")


class ClipError(ValueError):
    """A clip breaks the format; the message names the field (and the file, when loading)."""


@dataclass(frozen=True)
class MotionClip:
    """One clip of one player in player 0's body-world frame (pelvis near x = -1.82 m, facing +x).

    `qpos` rows are the free joint (position, (w, x, y, z)) then the 31 hinges in `joint_names`
    order. `contact_frame` is -1 for footwork; for strokes `meta["contact"]` repeats the paddle's
    position, forehand-face normal and velocity at that frame.
    """

    fps: float
    qpos: np.ndarray  # (T, 38)
    body_pos: np.ndarray  # (T, 15, 3)
    paddle_pos: np.ndarray  # (T, 3)
    paddle_quat: np.ndarray  # (T, 4)
    paddle_vel: np.ndarray  # (T, 3)
    foot_contact: np.ndarray  # (T, 2) bool: right, left foot planted
    skill: str
    contact_frame: int
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.qpos.shape[0])

    @property
    def duration_s(self) -> float:
        return (self.n_frames - 1) / self.fps

    @property
    def config(self) -> PlayerConfig:
        return PlayerConfig(self.meta["handedness"], float(self.meta["height_m"]))

    @property
    def joints(self) -> np.ndarray:
        """(T, 31) hinge angles, rad."""
        return self.qpos[:, ROOT_QPOS:]

    @property
    def contact_speed_mps(self) -> float:
        """Paddle speed at the contact frame (NaN for footwork)."""
        if self.contact_frame < 0:
            return math.nan
        return float(np.linalg.norm(self.paddle_vel[self.contact_frame]))

    def validate(self) -> None:
        """Raise ClipError naming the first field that breaks the format."""
        validate_clip(self)


def _fail(field_name: str, why: str) -> ClipError:
    return ClipError(f"{field_name}: {why}")


def _check_array(name: str, a: np.ndarray, shape: tuple[int, ...]) -> None:
    if a.shape != shape:
        raise _fail(name, f"shape {a.shape}, expected {shape}")
    if a.dtype != bool and not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a.reshape(a.shape[0], -1)))[0, 0]
        raise _fail(name, f"non-finite value (NaN or inf) at frame {bad}")


def _check_meta(meta: Any) -> PlayerConfig:
    if not isinstance(meta, dict):
        raise _fail("meta", "must be a JSON object")
    missing = [k for k in _META_KEYS if k not in meta]
    if missing:
        raise _fail("meta", f"missing keys {missing}")
    if meta["format_version"] != FORMAT_VERSION:
        raise _fail("meta.format_version", f"{meta['format_version']!r}, this reader knows {FORMAT_VERSION}")
    if meta["handedness"] not in HANDEDNESS:
        raise _fail("meta.handedness", f"{meta['handedness']!r}, expected one of {HANDEDNESS}")
    try:
        config = PlayerConfig(meta["handedness"], float(meta["height_m"]))
    except (TypeError, ValueError) as e:
        raise _fail("meta.height_m", str(e)) from None
    if tuple(meta["joint_names"]) != joint_names(config):
        raise _fail("meta.joint_names", f"{len(meta['joint_names'])} names that are not this humanoid's 31")
    if tuple(meta["body_names"]) != BODY_NAMES:
        raise _fail("meta.body_names", "not the humanoid's 15 body names in order")
    gen = meta["generator"]
    if not isinstance(gen, dict) or not {"name", "params"} <= set(gen):
        raise _fail("meta.generator", "must say what made the clip: {'name': ..., 'params': {...}}")
    return config


def validate_clip(clip: MotionClip) -> None:
    """Check shapes, finiteness, joint limits, labels and the contact summary; raise ClipError."""
    if not isinstance(clip.fps, int | float) or not math.isfinite(clip.fps) or clip.fps < MIN_FPS:
        raise _fail("fps", f"{clip.fps!r}; must be a number >= {MIN_FPS:g}")
    q = np.asarray(clip.qpos)
    if q.ndim != 2 or q.shape[1] != ROOT_QPOS + NUM_HINGES:
        raise _fail(
            "qpos",
            f"shape {q.shape}: expected (T, {ROOT_QPOS + NUM_HINGES}), the root's 7 then "
            f"{NUM_HINGES} joint angles (got {q.shape[-1] - ROOT_QPOS if q.ndim == 2 else '?'} joints)",
        )
    t = q.shape[0]
    if t < 2:
        raise _fail("qpos", f"{t} frames; a clip needs at least 2")
    _check_array("qpos", q, (t, ROOT_QPOS + NUM_HINGES))
    _check_array("body_pos", np.asarray(clip.body_pos), (t, len(BODY_NAMES), 3))
    _check_array("paddle_pos", np.asarray(clip.paddle_pos), (t, 3))
    _check_array("paddle_quat", np.asarray(clip.paddle_quat), (t, 4))
    _check_array("paddle_vel", np.asarray(clip.paddle_vel), (t, 3))
    _check_array("foot_contact", np.asarray(clip.foot_contact), (t, 2))
    if np.asarray(clip.foot_contact).dtype != bool:
        raise _fail("foot_contact", "must be boolean")
    for name, quats in (("qpos root quaternion", q[:, 3:7]), ("paddle_quat", np.asarray(clip.paddle_quat))):
        err = np.abs(np.linalg.norm(quats, axis=1) - 1.0)
        if err.max() > _QUAT_NORM_TOL:
            raise _fail(
                name, f"not a unit quaternion at frame {int(err.argmax())} (|q| - 1 = {err.max():.2e})"
            )
    config = _check_meta(clip.meta)
    lo, hi = joint_ranges_rad(config).T
    names = joint_names(config)
    over = np.maximum(lo - LIMIT_TOL_RAD - q[:, ROOT_QPOS:], q[:, ROOT_QPOS:] - hi - LIMIT_TOL_RAD)
    if over.max() > 0:
        f, j = np.unravel_index(int(over.argmax()), over.shape)
        raise _fail(
            "qpos",
            f"joint {names[j]} at frame {f} is {math.degrees(q[f, ROOT_QPOS + j]):.2f} deg, outside its "
            f"limits [{math.degrees(lo[j]):.1f}, {math.degrees(hi[j]):.1f}] deg",
        )
    if clip.skill not in LABELS:
        raise _fail("skill", f"{clip.skill!r}; expected one of {LABELS}")
    _check_contact(clip, t)


def _check_contact(clip: MotionClip, t: int) -> None:
    cf = clip.contact_frame
    if isinstance(cf, bool) or not isinstance(cf, int | np.integer):
        raise _fail("contact_frame", f"{cf!r} is not an integer")
    if clip.skill in FOOTWORK:
        if cf != -1:
            raise _fail("contact_frame", f"{cf} for footwork {clip.skill!r}; footwork has none (-1)")
        return
    if not 0 <= cf < t:
        raise _fail("contact_frame", f"{cf}; a stroke needs a frame in [0, {t})")
    contact = clip.meta.get("contact")
    if not isinstance(contact, dict):
        raise _fail("meta.contact", "a stroke needs the paddle's position, normal and velocity at contact")
    expected = {
        "paddle_pos": clip.paddle_pos[cf],
        "paddle_normal": paddle_normal(clip.paddle_quat[cf]),
        "paddle_vel": clip.paddle_vel[cf],
    }
    for key, value in expected.items():
        got = np.asarray(contact.get(key, []), dtype=float)
        if got.shape != (3,) or not np.allclose(got, value, atol=_CONTACT_TOL):
            raise _fail(f"meta.contact.{key}", f"{got.tolist()} disagrees with frame {cf} ({value.tolist()})")


def contact_summary(
    paddle_pos: np.ndarray, paddle_quat: np.ndarray, paddle_vel: np.ndarray, frame: int
) -> dict:
    """meta["contact"]: the paddle's position, normal, velocity and speed at the contact frame."""
    return {
        "frame": int(frame),
        "paddle_pos": paddle_pos[frame].tolist(),
        "paddle_normal": paddle_normal(paddle_quat[frame]).tolist(),
        "paddle_vel": paddle_vel[frame].tolist(),
        "paddle_speed_mps": float(np.linalg.norm(paddle_vel[frame])),
    }


def save_clip(clip: MotionClip, path: str | Path) -> Path:
    """Validate and write the clip atomically as a byte-reproducible compressed `.npz`."""
    clip.validate()
    path = Path(path)
    fields = {
        "fps": np.float64(clip.fps),
        **{
            name: np.asarray(getattr(clip, name), dtype=np.float32 if name in FLOAT32_ARRAYS else None)
            for name in ARRAYS
        },
        "skill": np.str_(clip.skill),
        "contact_frame": np.int64(clip.contact_frame),
        "meta": np.str_(json.dumps(clip.meta, sort_keys=True)),
    }
    return write_archive(path, fields)


def load_clip(path: str | Path) -> MotionClip:
    """Read and validate a clip; ClipError names the file and what is wrong."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("fps", *ARRAYS, "skill", "contact_frame", "meta") if k not in z.files]
            if missing:
                raise _fail("file", f"missing fields {missing}")
            raw = {k: z[k] for k in z.files}
    except (OSError, zipfile.BadZipFile, ValueError) as e:
        if isinstance(e, ClipError):
            raise ClipError(f"{path}: {e}") from None
        raise ClipError(f"{path}: not a readable clip archive ({e})") from None
    try:
        meta = json.loads(str(raw["meta"]))
    except json.JSONDecodeError as e:
        raise ClipError(f"{path}: meta: not JSON ({e})") from None
    clip = MotionClip(
        fps=float(raw["fps"]),
        qpos=raw["qpos"].astype(float),
        body_pos=raw["body_pos"].astype(float),
        paddle_pos=raw["paddle_pos"].astype(float),
        paddle_quat=raw["paddle_quat"].astype(float),
        paddle_vel=raw["paddle_vel"].astype(float),
        foot_contact=raw["foot_contact"],
        skill=str(raw["skill"]),
        contact_frame=int(raw["contact_frame"]),
        meta=meta,
    )
    try:
        clip.validate()
    except ClipError as e:
        raise ClipError(f"{path}: {e}") from None
    return clip
