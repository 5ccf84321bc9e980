"""A person's paddle poses: read from a file, validated, and interpolated at any time.

A pose file is CSV with the header `t,x,y,z,qw,qx,qy,qz` (one sample a line) or JSON with the same
fields (`{"poses": [{"t": ..., "x": ..., ...}, ...]}` or the bare list): time in seconds of the
simulation's clock, the paddle frame's origin (the blade's centre) in metres, and its orientation as a
unit quaternion (w, x, y, z) whose local +z is the forehand face's normal (sim_backend.world.paddle).
Between samples the position is linear and the rotation a slerp; before the first and after the last
sample the pose holds.
"""

from __future__ import annotations

import bisect
import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

from sim_backend.world.dimensions import FLOOR

Vec = tuple[float, float, float]
Quat = tuple[float, float, float, float]
FIELDS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")
# How far a quaternion's norm may be from 1 (files written with 6 decimals are within 1e-5).
UNIT_TOLERANCE = 1e-3
# The arena a pose must lie in: above the floor's area, between the floor and this height.
CEILING_M = 3.0


class PoseError(ValueError):
    """A pose file that can't be played; the message names the file and the line or entry."""


@dataclass(frozen=True)
class PoseTrack:
    """Samples of a paddle's pose (times strictly increasing, unit quaternions on one hemisphere)."""

    t_s: tuple[float, ...]
    pos: tuple[Vec, ...]
    quat: tuple[Quat, ...]

    def at(self, t: float) -> tuple[Vec, Quat]:
        """The pose at time `t`: linear in position, slerp in rotation, held outside the samples."""
        times = self.t_s
        if t <= times[0]:
            return self.pos[0], self.quat[0]
        if t >= times[-1]:
            return self.pos[-1], self.quat[-1]
        i = bisect.bisect_right(times, t) - 1
        s = (t - times[i]) / (times[i + 1] - times[i])
        p0, p1 = self.pos[i], self.pos[i + 1]
        pos = (p0[0] + s * (p1[0] - p0[0]), p0[1] + s * (p1[1] - p0[1]), p0[2] + s * (p1[2] - p0[2]))
        return pos, slerp(self.quat[i], self.quat[i + 1], s)

    @property
    def duration_s(self) -> float:
        return self.t_s[-1] - self.t_s[0]


def slerp(q0: Quat, q1: Quat, s: float) -> Quat:
    """Spherical interpolation from q0 (s = 0) to q1 (s = 1) the short way round."""
    d = sum(a * b for a, b in zip(q0, q1, strict=True))
    if d < 0.0:
        q1, d = tuple(-c for c in q1), -d
    if d > 0.9995:  # nearly equal: linear, renormalised (sin of a tiny angle loses precision)
        q = tuple(a + s * (b - a) for a, b in zip(q0, q1, strict=True))
    else:
        theta = math.acos(d)
        w0, w1 = math.sin((1.0 - s) * theta), math.sin(s * theta)
        q = tuple(w0 * a + w1 * b for a, b in zip(q0, q1, strict=True))
    n = math.sqrt(sum(c * c for c in q))
    return tuple(c / n for c in q)


def track_from_rows(rows: list[tuple[str, list]], source: str) -> PoseTrack:
    """A validated PoseTrack from (where, [t, x, y, z, qw, qx, qy, qz]) rows; `where` names each in errors."""
    if not rows:
        raise PoseError(f"{source}: no poses")
    times: list[float] = []
    positions: list[Vec] = []
    quats: list[Quat] = []
    half_x, half_y = FLOOR.length_m / 2, FLOOR.width_m / 2
    for where, values in rows:
        at = f"{source}, {where}"
        numbers = []
        for name, value in zip(FIELDS, values, strict=True):
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise PoseError(f"{at}: {name} is not a number: {value!r}") from None
            if isinstance(value, bool) or not math.isfinite(v):
                raise PoseError(f"{at}: {name} must be a finite number, got {value!r}")
            numbers.append(v)
        t, x, y, z, *q = numbers
        if times and t <= times[-1]:
            raise PoseError(f"{at}: time {t:g} s is not after the previous sample's {times[-1]:g} s")
        if not (abs(x) <= half_x and abs(y) <= half_y and 0.0 <= z <= CEILING_M):
            raise PoseError(
                f"{at}: position ({x:g}, {y:g}, {z:g}) m is outside the arena "
                f"(|x| <= {half_x:g}, |y| <= {half_y:g}, 0 <= z <= {CEILING_M:g})"
            )
        norm = math.sqrt(sum(c * c for c in q))
        if abs(norm - 1.0) > UNIT_TOLERANCE:
            raise PoseError(
                f"{at}: quaternion (qw, qx, qy, qz) has norm {norm:.6g}, not 1 (within {UNIT_TOLERANCE:g})"
            )
        quat = tuple(c / norm for c in q)
        # One hemisphere throughout, so each slerp and each velocity takes the short way.
        if quats and sum(a * b for a, b in zip(quats[-1], quat, strict=True)) < 0.0:
            quat = tuple(-c for c in quat)
        times.append(t)
        positions.append((x, y, z))
        quats.append(quat)
    return PoseTrack(tuple(times), tuple(positions), tuple(quats))


def _csv_rows(text: str, source: str) -> list[tuple[str, list]]:
    lines = text.splitlines()
    header = [h.strip() for h in lines[0].split(",")] if lines else []
    if tuple(header) != FIELDS:
        raise PoseError(f"{source}, line 1: header must be {','.join(FIELDS)}, got {','.join(header)!r}")
    rows = []
    for number, row in enumerate(csv.reader(lines[1:]), start=2):
        if not row or all(not c.strip() for c in row):
            continue  # blank lines (a trailing newline, spacing) carry no sample
        if len(row) != len(FIELDS):
            raise PoseError(f"{source}, line {number}: expected {len(FIELDS)} values, got {len(row)}")
        rows.append((f"line {number}", [c.strip() for c in row]))
    return rows


def _json_rows(text: str, source: str) -> list[tuple[str, list]]:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise PoseError(f"{source}: not valid JSON: {e}") from None
    items = data.get("poses") if isinstance(data, dict) else data
    if not isinstance(items, list):
        raise PoseError(f"{source}: expected a list of poses, or an object with one under 'poses'")
    rows = []
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise PoseError(f"{source}, poses[{i}]: each pose is an object with {', '.join(FIELDS)}")
        missing = [name for name in FIELDS if name not in item]
        if missing:
            raise PoseError(f"{source}, poses[{i}]: missing {', '.join(missing)}")
        rows.append((f"poses[{i}]", [item[name] for name in FIELDS]))
    return rows


def load_poses(path: str | Path) -> PoseTrack:
    """Read and validate a pose file (JSON when it ends in .json, else CSV)."""
    path = Path(path)
    source = f"pose file {str(path)!r}"
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise PoseError(f"{source} does not exist") from None
    except (OSError, UnicodeDecodeError) as e:
        raise PoseError(f"{source} can't be read: {e}") from None
    rows = _json_rows(text, source) if path.suffix.lower() == ".json" else _csv_rows(text, source)
    return track_from_rows(rows, source)


def write_poses_csv(path: str | Path, t_s, pos, quat) -> Path:
    """Write samples (times (n,), positions (n, 3), quaternions (n, 4)) as a pose file's CSV."""
    path = Path(path)
    lines = [",".join(FIELDS)]
    for t, p, q in zip(t_s, pos, quat, strict=True):
        lines.append(",".join(f"{float(v):.9g}" for v in (t, *p, *q)))
    path.write_text("\n".join(lines) + "\n")
    return path
