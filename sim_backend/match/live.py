"""Live play: a match against a person whose paddle moves as they move it, shown while it plays.

The add-on runs this in its child process (addon/worker.py `--live`); the person's side is the person
player whose `poses` is LIVE_POSES, its pose source `LivePoses` (sim_backend.io.live), which holds the
simulation to the wall clock. Lines of text in and out:

- in: `pose x y z qw qx qy qz` (the person's paddle now, world frame), `stop` (end the match: the point
  in play is voided, "ended"); the end of the input stops it too.
- out: `frame {json}` every 1 / `frame_hz` of simulated time: `t`, `ball` (x, y, z, qw, qx, qy, qz),
  `paddles` (per player the same 7), `bodies` (per player a list of 7 per body, empty without one),
  `score` (games and points), `lag_s` (how far the simulation is behind the wall clock); the first also
  `meta` (the recording's meta: players with their body names, arena, settings);
  then `done <path>` (the recording, saved) or `error <message>`.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable, Iterable
from pathlib import Path

from sim_backend.io.live import LivePoses, start_pose
from sim_backend.io.poses import PoseError
from sim_backend.io.recording import make_meta, save_recording
from sim_backend.match.loop import simulate
from sim_backend.settings import LIVE_POSES, MatchSettings, SettingsError


def live_person(settings: MatchSettings) -> int:
    """The side of the match's one live person (SettingsError when it has none or two)."""
    sides = [i for i, p in enumerate(settings.players) if p.kind == "person" and p.poses == LIVE_POSES]
    if len(sides) != 1:
        raise SettingsError(
            f"live play needs exactly one person player whose poses are {LIVE_POSES!r}, got {len(sides)}"
        )
    return sides[0]


def _row(pos, quat, digits: int | None = 5) -> list[float]:
    """7 numbers of a pose; `digits` None: exactly (the first frame, from which the rigs' rest is built as
    a bake of the recording builds it)."""
    return [float(v) if digits is None else round(float(v), digits) for v in (*pos, *quat)]


class LiveMatch:
    """A live match: the person's poses in (`take`), frames out (`write`), the recording at the end (`run`)."""

    def __init__(self, settings: MatchSettings, write: Callable[[str], None], frame_hz: float = 60.0,
                 poses: LivePoses | None = None) -> None:  # fmt: skip
        self.settings = settings
        self.side = live_person(settings)
        self.write = write
        self.poses = poses or LivePoses(*start_pose(self.side))
        self.stopped = threading.Event()
        self.frame_s = 1.0 / frame_hz
        self._next_frame = 0.0
        self.frames_written = 0
        self.bad_lines = 0

    def take(self, line: str) -> None:
        """One line of input: a pose or `stop` (anything else is counted and ignored, never fatal)."""
        kind, _, rest = line.strip().partition(" ")
        if kind == "stop":
            self.stopped.set()
        elif kind == "pose":
            try:
                v = [float(x) for x in rest.split()]
                if len(v) != 7:
                    raise ValueError(len(v))
                self.poses.put(v[0:3], v[3:7])
            except (ValueError, PoseError):
                self.bad_lines += 1
        elif kind:
            self.bad_lines += 1

    def listen(self, lines: Iterable[str]) -> threading.Thread:
        """Take `lines` on a thread of their own (stdin); their end stops the match."""

        def read() -> None:
            for line in lines:
                self.take(line)
            self.stopped.set()

        thread = threading.Thread(target=read, daemon=True)
        thread.start()
        return thread

    def _watch(self, t: float, frame: dict) -> None:
        if t + 1e-9 < self._next_frame:
            return
        self._next_frame = t + self.frame_s
        score = frame["score"]
        digits = None if self.frames_written == 0 else 5
        out = {
            "t": round(t, 5),
            "ball": _row(frame["ball_pos"], frame["ball_quat"]),
            "paddles": [_row(p, q) for p, q in zip(frame["paddle_pos"], frame["paddle_quat"], strict=True)],
            "bodies": [
                [_row(p, q, digits) for p, q in zip(bp, bq, strict=True)]
                for bp, bq in zip(frame["body_pos"], frame["body_quat"], strict=True)
            ],  # fmt: skip
            "score": {"games": list(score.games), "points": list(score.points)},
            "lag_s": round(self.poses.lag_s(t), 4),
        }
        if self.frames_written == 0:
            out["meta"] = make_meta(self.settings.rate_hz, frame["players"], seed=self.settings.seed,
                                    settings=self.settings.to_dict())  # fmt: skip
        self.write("frame " + json.dumps(out, separators=(",", ":")))
        self.frames_written += 1

    def run(self, out: str | Path) -> Path:
        """Play until the points are played or the match is stopped; save the recording at `out`."""
        recording = simulate(self.settings, watch=self._watch, stop=self.stopped.is_set,
                             tracks={self.side: self.poses}, record_decisions=True)  # fmt: skip
        save_recording(recording, out)
        self.write(f"done {out}")
        return Path(out)
