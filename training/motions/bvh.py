"""BVH motion capture: parse the hierarchy and motion, and compute every bone's world position per frame."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

_ROTATIONS = {"Xrotation": 0, "Yrotation": 1, "Zrotation": 2}
_POSITIONS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}


class BvhError(ValueError):
    """The BVH file is malformed or lacks what retargeting needs; the message says where."""


@dataclass(frozen=True)
class Bone:
    name: str
    parent: int  # -1 for the root
    offset: np.ndarray  # (3,) in the file's units and axes
    channels: tuple[str, ...]


@dataclass(frozen=True)
class BvhClip:
    """The skeleton and its motion: `values` (frames, channels) in file order, `frame_time_s`."""

    bones: tuple[Bone, ...]
    values: np.ndarray
    frame_time_s: float

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.bones)

    def world_positions(self) -> np.ndarray:
        """(frames, bones, 3) joint positions in the file's axes and units."""
        n = self.values.shape[0]
        rot = np.empty((n, len(self.bones), 3, 3))
        pos = np.empty((n, len(self.bones), 3))
        col = 0
        for i, b in enumerate(self.bones):
            local_r = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
            local_p = np.broadcast_to(b.offset, (n, 3)).copy()
            for ch in b.channels:
                v = self.values[:, col]
                col += 1
                if ch in _POSITIONS:
                    local_p[:, _POSITIONS[ch]] += v
                else:
                    local_r = local_r @ _axis_rotation(_ROTATIONS[ch], np.radians(v))
            if b.parent < 0:
                rot[:, i], pos[:, i] = local_r, local_p
            else:
                rot[:, i] = rot[:, b.parent] @ local_r
                pos[:, i] = pos[:, b.parent] + np.einsum("nij,nj->ni", rot[:, b.parent], local_p)
        return pos


def _axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    r = np.zeros((len(angle), 3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    r[:, axis, axis] = 1
    r[:, i, i], r[:, i, j], r[:, j, i], r[:, j, j] = c, -s, s, c
    return r


def parse_bvh(text: str, source: str = "<bvh>") -> BvhClip:
    """Parse BVH text; BvhError names the line or bone at fault."""
    tokens = text.split()
    pos = 0

    def take(what: str) -> str:
        nonlocal pos
        if pos >= len(tokens):
            raise BvhError(f"{source}: file ends where {what} was expected")
        pos += 1
        return tokens[pos - 1]

    def number(what: str) -> float:
        tok = take(what)
        try:
            return float(tok)
        except ValueError:
            raise BvhError(f"{source}: {what}: {tok!r} is not a number") from None

    if take("HIERARCHY") != "HIERARCHY":
        raise BvhError(f"{source}: does not start with HIERARCHY")
    bones: list[Bone] = []
    stack: list[int] = []
    kind = take("ROOT")
    if kind != "ROOT":
        raise BvhError(f"{source}: expected ROOT, got {kind!r}")
    name = take("the root's name")
    while True:
        if take("{") != "{":
            raise BvhError(f"{source}: bone {name}: expected '{{'")
        if take("OFFSET") != "OFFSET":
            raise BvhError(f"{source}: bone {name}: expected OFFSET")
        offset = np.array([number(f"{name} OFFSET") for _ in range(3)])
        channels: tuple[str, ...] = ()
        if name is not None:
            if take("CHANNELS") != "CHANNELS":
                raise BvhError(f"{source}: bone {name}: missing CHANNELS")
            count = int(number(f"{name} CHANNELS count"))
            channels = tuple(take(f"{name} channel") for _ in range(count))
            bad = [c for c in channels if c not in _ROTATIONS and c not in _POSITIONS]
            if bad:
                raise BvhError(f"{source}: bone {name}: unknown channels {bad}")
            bones.append(Bone(name, stack[-1] if stack else -1, offset, channels))
            stack.append(len(bones) - 1)
        else:
            stack.append(-2)  # an End Site: no bone, no channels
        # Children, end sites and closing braces until this level closes.
        while True:
            tok = take("JOINT, End or }")
            if tok == "}":
                stack.pop()
                if not stack:
                    break
                continue
            if tok == "JOINT":
                name = take("a joint name")
                break
            if tok == "End":
                take("Site")
                name = None
                break
            raise BvhError(f"{source}: unexpected {tok!r} in the hierarchy")
        if not stack:
            break
    if take("MOTION") != "MOTION":
        raise BvhError(f"{source}: expected MOTION after the hierarchy")
    take("Frames:")
    frames = int(number("Frames"))
    take("Frame")
    take("Time:")
    frame_time = number("Frame Time")
    if not frame_time > 0:
        raise BvhError(f"{source}: Frame Time must be positive, got {frame_time}")
    width = sum(len(b.channels) for b in bones)
    rest = tokens[pos:]
    if len(rest) != frames * width:
        raise BvhError(
            f"{source}: missing channels: {frames} frames x {width} channels need {frames * width} values, "
            f"the file has {len(rest)}"
        )
    try:
        values = np.array(rest, dtype=float).reshape(frames, width)
    except ValueError:
        raise BvhError(f"{source}: the motion holds a value that is not a number") from None
    if not np.all(np.isfinite(values)):
        raise BvhError(f"{source}: the motion holds NaN or inf")
    root = bones[0]
    if not all(c in root.channels for c in _POSITIONS):
        raise BvhError(f"{source}: missing channels: root {root.name} has no X/Y/Z position channels")
    return BvhClip(tuple(bones), values, frame_time)


def load_bvh(path: str | Path) -> BvhClip:
    path = Path(path)
    return parse_bvh(path.read_text(), str(path))
