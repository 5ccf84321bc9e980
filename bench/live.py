"""Live play benchmark: Play Live against a whole-body humanoid on one core, as the add-on runs it.

    .venv-bpy311/bin/python bench/live.py              # 20 s of play; writes the "Play Live" section
    .venv-bpy311/bin/python bench/live.py --seconds 5  # to check the script

The installed extension's LiveSession (addon/live.py) in a scene with the arena: player 0 Person (live),
player 1 a humanoid on the whole-body controller that serves. This process and the match's child process
are pinned to one core together (the target: >= 30 fps there). A scripted mouse sweeps the paddle
across the plane and the interface's timer ticks at 60 Hz, as the operator's does; each tick takes in the
child's frames and shows the latest on the ball, paddles and the built-in rig. Measured: frames shown
per second of wall clock, how far the simulation runs behind the wall clock, and what a tick costs
here (the viewport's own drawing is not in it: a background Blender has none).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
from blender_session import install_extension  # noqa: E402
from sections import write_section  # noqa: E402


def _module(name: str):
    return sys.modules[next(n for n in sys.modules if n.endswith(f"tabletennis_sim.addon.{name}"))]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=20.0, help="wall-clock seconds of play")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # the child inherits the one core
    bpy = install_extension()
    live, props = _module("live"), _module("props")
    from sim_backend.world.dimensions import TABLE

    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.tabletennis.create_arena()
    s = bpy.context.scene.tabletennis
    s.player_0.kind = "live"
    s.player_1.kind = "humanoid"
    s.player_1.controller = "WBC"
    s.first_server, s.points = 1, 200
    out = Path(tempfile.mkdtemp(prefix="tts-bench-live-")) / "live.npz"
    session = live.LiveSession(bpy.context, live.live_request(s, props), out, 0)
    camera = np.array([-4.0, 0.0, 1.5])
    x_plane = -(TABLE.half_length_m + session.controls.depth_m)
    session.start()
    ticks, tick_s, lags = 0, [], []
    started = time.monotonic()
    first_frame = None
    while True:
        now = time.monotonic()
        if first_frame is None and session.job.frame is not None:
            first_frame = now
        if first_frame is not None and now - first_frame > args.seconds and not session.ending:
            shown_fps = session.fps()
            session.stop()
        if not session.ending:
            u = now - started
            goal = np.array([x_plane, 0.5 * math.sin(1.3 * u), 1.0 + 0.15 * math.sin(2.1 * u)])
            session.mouse(camera, goal - camera)
        c = time.perf_counter()
        done = session.tick()
        if first_frame is not None and not session.ending:
            tick_s.append(time.perf_counter() - c)
            lags.append(session.job.frame["lag_s"])
        ticks += 1
        if done:
            break
        time.sleep(max(0.0, 1 / 60 - (time.monotonic() - now)))
    assert session.job.error is None, session.job.error
    shown = session.view.shown
    rec_s = float(np.load(out, allow_pickle=True)["time"][-1]) if out.exists() else float("nan")
    lag = np.array(lags) * 1000
    tick = np.array(tick_s) * 1000
    row = (
        f"| {args.seconds:.0f} | {shown_fps:.1f} | {np.median(lag):.0f} / {np.percentile(lag, 95):.0f} / "
        f"{lag.max():.0f} | {np.median(tick):.2f} / {np.percentile(tick, 95):.2f} | {session.poses_sent} |"
    )
    print(row, f"(recording {rec_s:.1f} s, {shown} frames shown)", flush=True)
    doc = write_section(
        "live",
        [
            "## Play Live (the mouse's paddle against a whole-body humanoid, one core)",
            "",
            f"Made by `.venv-bpy311/bin/python bench/live.py` with Blender {bpy.app.version_string} (bpy wheel, "
            f"Python {platform.python_version()}) on {platform.processor() or platform.machine()}; this process "
            "and the match's child process pinned to one core together. The interface's timer at 60 Hz: each "
            "tick takes in the child's frames and shows the latest on the ball, the paddles and the built-in "
            "rig (the viewport's drawing is not measured: a background Blender has none).",
            "",
            "| seconds played | frames shown per second | simulation behind the wall clock, ms (median / p95 / max) "
            "| a tick's cost here, ms (median / p95) | mouse poses sent |",
            "|---|---|---|---|---|",
            row,
        ],
    )
    print(f"wrote {doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
