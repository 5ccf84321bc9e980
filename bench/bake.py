"""Bake benchmark: seconds to bake 60 s of play at 60 fps in Blender (bpy wheel, installed extension).

    .venv-bpy311/bin/python bench/bake.py     # writes the "Baking in Blender" section of docs/benchmarks.md

Two recordings of exactly 60 s at 120 Hz: two humanoids (15 bones each, the heaviest bake) and two
floating players (ball and paddle keys with sub-frame contacts). Absolute wall-clock times; the
best of 3 bakes counts.
"""

from __future__ import annotations

import os
import platform
import re
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
from blender_session import install_extension  # noqa: E402
from sections import write_section  # noqa: E402

DURATION_S = 60.0
FPS = 60


def cut(rec, duration_s: float):
    """The first `duration_s` seconds of a recording (events up to then)."""
    from sim_backend.io.recording import Recording

    n = int((rec.time < rec.time[0] + duration_s + 1e-9).sum())
    return Recording(
        time=rec.time[:n],
        ball_pos=rec.ball_pos[:n],
        ball_vel=rec.ball_vel[:n],
        ball_quat=rec.ball_quat[:n],
        ball_spin=rec.ball_spin[:n],
        paddle_pos=rec.paddle_pos[:, :n],
        paddle_quat=rec.paddle_quat[:, :n],
        paddle_vel=rec.paddle_vel[:, :n],
        body_pos=rec.body_pos[:, :n],
        body_quat=rec.body_quat[:, :n],
        qpos=[q[:n] for q in rec.qpos],
        events=[e for e in rec.events if e["t"] <= rec.time[n - 1]],
        meta=rec.meta,
    )


def main() -> int:
    bpy = install_extension()
    from sim_backend.io.recording import save_recording
    from sim_backend.match.loop import simulate
    from sim_backend.settings import MatchSettings, PlayerSpec

    folder = Path(tempfile.mkdtemp(prefix="tts-bench-"))
    rows = []
    for label, kinds in (
        ("2 humanoids", ("humanoid", "humanoid")),
        ("2 floating paddles", ("floating", "floating")),
    ):
        players = tuple(PlayerSpec(kind=k) for k in kinds)
        rec = simulate(MatchSettings(mode="rally", points=40, seed=0, players=players))
        assert rec.time[-1] - rec.time[0] >= DURATION_S, f"{label}: only {rec.time[-1]:.1f} s of play"
        rec = cut(rec, DURATION_S)
        path = folder / f"{kinds[0]}.npz"
        save_recording(rec, path)
        times = []
        for _ in range(3):
            bpy.ops.wm.read_homefile(use_empty=True)
            scene = bpy.context.scene
            scene.render.fps, scene.render.fps_base = FPS, 1.0
            scene.tabletennis.recording_path = str(path)
            start = time.perf_counter()
            assert bpy.ops.tabletennis.bake() == {"FINISHED"}
            times.append(time.perf_counter() - start)
        n_keys = int(re.search(r"Baked (\d+) keys", scene.tabletennis.status).group(1))
        hits = sum(e["kind"] == "hit" for e in rec.events)
        rows.append(f"| {label} | {rec.n_frames} | {hits} | {n_keys} | {min(times):.2f} |")
        print(rows[-1], flush=True)
    doc = write_section(
        "bake",
        [
            "## Baking in Blender (60 s of play at 60 fps)",
            "",
            f"Made by `.venv-bpy311/bin/python bench/bake.py` with Blender {bpy.app.version_string} (bpy wheel, "
            f"Python {platform.python_version()}) on {platform.processor() or platform.machine()}, "
            f"{os.cpu_count()} cores (shared). Each bake: the Bake operator from an empty file, reading the "
            "recording, building the built-in characters and writing every key; best of 3.",
            "",
            "| players | recording frames (120 Hz) | hits | keys written | bake s |",
            "|---|---|---|---|---|",
            *rows,
        ],
    )
    print(f"wrote {doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
