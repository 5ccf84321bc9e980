"""Run a simulation outside Blender's process: a job that starts this file under Blender's Python.

`import mujoco` inside the Blender GUI fails on some Windows builds (mujoco issue 2966), and a long
simulation must not freeze the UI, so the GUI runs `simulate` in a child process. The child prints
`progress <fraction> <text>` lines and `done <path>` or `error <message>`; cancelling terminates it,
and since recordings are written atomically nothing is half-written. This file never imports bpy.
"""

from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

EXTENSION_ROOT = Path(__file__).resolve().parents[1]


def _optional_float(value) -> float | None:
    return None if value is None else float(value)


def match_settings(request: dict[str, Any]):
    """A `MatchSettings` from the plain dict the add-on writes (see props.settings_request)."""
    from sim_backend.settings import DEFAULT_TOSS_HEIGHT_M, MatchSettings, PlayerSpec, Shot

    players = tuple(
        PlayerSpec(
            kind=p["kind"],
            handedness=p["handedness"],
            height_m=float(p["height_m"]),
            normal_noise_rad=float(p.get("normal_noise_rad", PlayerSpec.normal_noise_rad)),
            speed_noise=float(p.get("speed_noise", PlayerSpec.speed_noise)),
            controller=str(p.get("controller", "")),
            strategy=str(p.get("strategy", PlayerSpec.strategy)),
            limits=str(p.get("limits", PlayerSpec.limits)),
            temperature=float(p.get("temperature", PlayerSpec.temperature)),
            target_spread=float(p.get("target_spread", PlayerSpec.target_spread)),
            aggressiveness=float(p.get("aggressiveness", PlayerSpec.aggressiveness)),
            skill_weights=tuple(float(w) for w in p.get("skill_weights", PlayerSpec.skill_weights)),
            poses=str(p.get("poses", "")),
        )
        for p in request["players"]
    )
    shots = tuple(
        Shot(
            s["skill"],
            (float(s["target"][0]), float(s["target"][1])),
            s.get("player"),
            str(s.get("speed", "")),
            float(s.get("arc_m", 0.0)),
            s.get("hit"),
            str(s.get("spin", "")),
        )
        for s in request.get("shots", [])
    )
    return MatchSettings(
        mode=request["mode"],
        points=int(request["points"]),
        n_games=int(request.get("n_games", 1)),
        seed=int(request["seed"]),
        players=players,
        shots=shots,
        first_server=int(request.get("first_server", 0)),
        serve_depth_m=_optional_float(request.get("serve_depth_m")),
        serve_y_m=_optional_float(request.get("serve_y_m")),
        toss_height_m=float(request.get("toss_height_m", DEFAULT_TOSS_HEIGHT_M)),
        rate_hz=float(request["rate_hz"]),
    )


def simulate_to_file(request: dict[str, Any], out: str | os.PathLike[str], progress=None) -> Path:
    """Simulate `request` in this process and save the recording at `out` (atomically)."""
    from sim_backend.io.recording import save_recording
    from sim_backend.match.loop import simulate

    recording = simulate(match_settings(request), progress=progress)
    Path(out).parent.mkdir(parents=True, exist_ok=True)  # as the child process's job makes it
    save_recording(recording, out)
    return Path(out)


def child_environment() -> dict[str, str]:
    """This process's environment with its module path, so the child finds sim_backend, numpy and mujoco."""
    env = dict(os.environ)
    paths = [str(EXTENSION_ROOT), *[p for p in sys.path if p and Path(p).exists()]]
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(paths))
    return env


@dataclass
class SimulationJob:
    """A simulation running in a child process; `poll()` drains its progress without blocking."""

    request: dict[str, Any]
    out: Path
    process: subprocess.Popen | None = None
    fraction: float = 0.0
    text: str = "starting"
    result: Path | None = None
    error: str | None = None
    _lines: queue.Queue = field(default_factory=queue.Queue)
    _stderr: list[str] = field(default_factory=list)

    _mode: tuple[str, ...] = ()  # the child's mode arguments (LiveJob: --live)

    def start(self) -> None:
        self.out.parent.mkdir(parents=True, exist_ok=True)
        self.process = subprocess.Popen(
            [sys.executable, "-u", str(Path(__file__)), *self._mode, json.dumps(self.request), str(self.out)],
            stdin=subprocess.PIPE if self._mode else None,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=child_environment(),
        )
        threading.Thread(target=self._read, args=(self.process.stdout, self._lines), daemon=True).start()
        threading.Thread(target=self._drain_stderr, daemon=True).start()

    @staticmethod
    def _read(stream, lines: queue.Queue) -> None:
        for line in stream:
            lines.put(line.rstrip("\n"))

    def _drain_stderr(self) -> None:
        assert self.process is not None and self.process.stderr is not None
        for line in self.process.stderr:
            self._stderr.append(line)
            del self._stderr[:-40]

    def poll(self) -> bool:
        """Take in what the child said; True once it has finished (see `result` / `error`)."""
        while True:
            try:
                line = self._lines.get_nowait()
            except queue.Empty:
                break
            kind, _, rest = line.partition(" ")
            if kind == "progress":
                value, _, self.text = rest.partition(" ")
                self.fraction = float(value)
            elif kind == "frame":
                self._take_frame(rest)
            elif kind == "done":
                self.result = Path(rest)
            elif kind == "error":
                self.error = rest
        assert self.process is not None
        if self.process.poll() is None:
            return False
        if not self._lines.empty():
            return self.poll()
        if self.result is None and self.error is None:
            tail = "".join(self._stderr[-10:]).strip()
            self.error = f"the simulation process exited with code {self.process.returncode}: {tail}"
        return True

    def _take_frame(self, rest: str) -> None:
        """A live match's frame (LiveJob); a plain simulation shows none."""

    def wait(self, timeout_s: float | None = None) -> None:
        """Block until the child ends (tests and background mode only)."""
        assert self.process is not None
        self.process.wait(timeout_s)
        while not self.poll():
            pass

    def cancel(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


@dataclass
class LiveJob(SimulationJob):
    """A live match in a child process (sim_backend.match.live): poses in through its stdin, frames out.

    `poll()` keeps the latest frame (`frame`), and the first (`first`: at full precision, the recording's own
    frame 0, from which a rig's rest is built) with the recording's meta (`meta`)."""

    frame: dict | None = None
    first: dict | None = None
    meta: dict | None = None
    frames_seen: int = 0
    _mode: tuple[str, ...] = ("--live",)

    def _send(self, line: str) -> None:
        if self.process is None or self.process.poll() is not None or self.process.stdin is None:
            return
        try:
            self.process.stdin.write(line + "\n")
            self.process.stdin.flush()
        except (BrokenPipeError, OSError, ValueError):  # the child has ended: poll() says how
            pass

    def send_pose(self, pos, quat) -> None:
        """The person's paddle is here now (world frame, the forehand face along local +z)."""
        self._send("pose " + " ".join(f"{float(v):.6f}" for v in (*pos, *quat)))

    def stop(self) -> None:
        """End the match (the point in play is voided); the child then saves the recording."""
        self._send("stop")

    def _take_frame(self, rest: str) -> None:
        frame = json.loads(rest)
        if "meta" in frame:
            self.meta = frame.pop("meta")
            self.first = frame
        self.frame = frame
        self.frames_seen += 1


def _main(argv: list[str]) -> int:
    if argv and argv[0] == "--live":
        return _live(argv[1:])
    request, out = json.loads(argv[0]), argv[1]

    def progress(fraction: float, text: str) -> bool:
        print(f"progress {fraction:.4f} {text}", flush=True)
        return False

    try:
        path = simulate_to_file(request, out, progress)
    except Exception as e:  # reported to the add-on, which shows it to the user
        print(f"error {type(e).__name__}: {e}", flush=True)
        return 1
    print(f"done {path}", flush=True)
    return 0


def _live(argv: list[str]) -> int:
    request, out = json.loads(argv[0]), argv[1]
    try:
        from sim_backend.match.live import LiveMatch

        match = LiveMatch(match_settings(request), lambda line: print(line, flush=True))
        match.listen(sys.stdin)
        match.run(out)
    except Exception as e:  # reported to the add-on, which shows it to the user
        print(f"error {type(e).__name__}: {e}", flush=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
