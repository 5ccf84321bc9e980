"""The motion clip format's constants, the paddle's face normal and the byte-reproducible archive writer.

numpy only (no MuJoCo): the backend's clip reader and writer (`sim_backend.skill.motion_clip`) and the
Blender add-on's clip exporter (addon/clip_writer.py, which may run inside Blender's UI process) both
write clips through this module. docs/motions.md describes the format.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np

from sim_backend.io.atomic import atomic_write
from sim_backend.skill.catalog import SKILLS

FORMAT_VERSION = 1
MIN_FPS = 60.0
ROOT_QPOS = 7
NUM_HINGES = 31
# Footwork clips carry no paddle contact; their label says which footwork pattern they are.
FOOTWORK = (
    "ready",
    "split_step",
    "shuffle_left",
    "shuffle_right",
    "crossover_left",
    "crossover_right",
    "recovery",
)
LABELS = (*SKILLS, *FOOTWORK)
# Per-frame arrays in the archive; joint angles keep full precision, everything derived from them by
# forward kinematics is stored as float32.
ARRAYS = ("qpos", "body_pos", "paddle_pos", "paddle_quat", "paddle_vel", "foot_contact")
FLOAT32_ARRAYS = ("body_pos", "paddle_pos", "paddle_quat", "paddle_vel")
# A fixed timestamp inside the archive keeps builds byte-for-byte reproducible.
ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def paddle_normal(quat_wxyz: np.ndarray) -> np.ndarray:
    """World forehand-face normal(s) (the paddle's local +z) of (w, x, y, z) quaternion(s) (..., 4)."""
    w, x, y, z = np.moveaxis(np.asarray(quat_wxyz, dtype=float), -1, 0)
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=-1)


def _npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asarray(a), allow_pickle=False)
    return buf.getvalue()


def write_archive(path: str | Path, fields: dict[str, np.ndarray]) -> Path:
    """Write `fields` atomically as a deflated `.npz` whose bytes depend only on the fields."""
    path = Path(path)
    with atomic_write(path, suffix=".npz") as tmp, zipfile.ZipFile(tmp, "w") as zf:
        for name, value in fields.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, _npy_bytes(value))
    return path
