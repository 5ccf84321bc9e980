"""Simulation outside Blender's process: the child process job, its progress, errors and cancelling."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import bpy

from tests.addon.helpers import load


def _worker():
    return sys.modules[next(n for n in sys.modules if n.endswith("tabletennis_sim.addon.worker"))]


def _request(**changes) -> dict:
    request = {
        "mode": "match",
        "points": 1,
        "seed": 4,
        "rate_hz": 120.0,
        "first_server": 0,
        "players": [{"kind": "floating", "handedness": "right", "height_m": 1.75}] * 2,
        "shots": [{"skill": "forehand_push", "target": [0.8, -0.2], "player": 0}],
    }
    request.update(changes)
    return request


def test_child_process_writes_the_recording(installed: Path, tmp_path: Path) -> None:
    job = _worker().SimulationJob(_request(), tmp_path / "child.npz")
    job.start()
    job.wait(120)
    assert job.error is None and job.result == tmp_path / "child.npz"
    assert job.fraction == 1.0
    rec = load(job.result)
    assert rec.meta["seed"] == 4 and rec.meta["settings"]["shots"][0]["skill"] == "forehand_push"
    # The directed shot is player 0's first stroke after the serve.
    strokes = [e for e in rec.events if e["kind"] == "hit" and e["player"] == 0 and e["skill"] is not None]
    assert strokes and strokes[0]["skill"] == "forehand_push" and strokes[0]["target"] == [0.8, -0.2]


def test_in_process_simulation_makes_the_recordings_folder(installed: Path, tmp_path: Path) -> None:
    """Under -b the add-on simulates in its own process: a recording path in a folder not yet made works
    there as in the child process (which makes it), instead of failing on the temporary file."""
    out = tmp_path / "not" / "yet" / "made.npz"
    assert _worker().simulate_to_file(_request(), out) == out
    assert load(out).meta["seed"] == 4


def test_child_process_reports_bad_settings(installed: Path, tmp_path: Path) -> None:
    bad = _request(players=[{"kind": "humanoid", "handedness": "right", "height_m": 2.5}] * 2)
    job = _worker().SimulationJob(bad, tmp_path / "bad.npz")
    job.start()
    job.wait(120)
    assert job.error is not None and "height_m" in job.error
    assert not (tmp_path / "bad.npz").exists()


def test_cancel_stops_the_child_and_writes_nothing(installed: Path, tmp_path: Path) -> None:
    job = _worker().SimulationJob(_request(mode="rally", points=400), tmp_path / "long.npz")
    job.start()
    time.sleep(1.0)
    assert not job.poll()
    job.cancel()
    assert job.process.poll() is not None
    assert list(tmp_path.iterdir()) == []


def test_background_operator_can_use_the_child_process(scene, tmp_path: Path) -> None:
    prefs = bpy.context.preferences.addons[
        next(a.module for a in bpy.context.preferences.addons if a.module.endswith("tabletennis_sim"))
    ].preferences
    prefs.background_in_process = False
    try:
        s = scene.tabletennis
        s.recording_path = str(tmp_path / "op.npz")
        s.points = 1
        assert bpy.ops.tabletennis.simulate() == {"FINISHED"}
    finally:
        prefs.background_in_process = True
    assert load(tmp_path / "op.npz").n_frames > 100
    assert scene.objects.get("TT Ball") is not None  # baked when done
