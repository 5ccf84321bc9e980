"""The one-command skill level at toy sizes: every stage runs, writes its bundle, and a re-run resumes."""

from __future__ import annotations

import json
from pathlib import Path

from sim_backend.skill.bundle import load_bundle
from sim_backend.skill.loaders import load_ball_control, load_mixer
from training.pipeline import skill_level


def test_the_skill_level_pipeline_runs_every_stage_and_skips_finished_ones(
    tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.chdir(Path(__file__).resolve().parents[2])
    out = tmp_path / "sl"
    sizes = dict(
        clip_samples=2048,
        sequence_samples=1024,
        balls=32,
        eval_balls=12,
        envs=8,
        mixer_balls=32,
        sheets=False,
    )
    log = skill_level(out, **sizes)
    tracker = load_bundle(out / "tracker" / "imitation_universal.npz")
    assert tracker.kind == "imitation" and tracker.manifest["velocity_feedforward"] is True
    # Both tracker stages are recorded launches of the one run directory.
    assert len(tracker.manifest["provenance"]["launches"]) == 2
    assert tracker.manifest["provenance"]["samples"] >= 3072
    ball = load_ball_control(
        out / "tracker" / "imitation_universal.npz", out / "ball_control" / "ball_control.npz"
    )
    assert ball is not None and ball.manifest["provenance"]["balls"] >= 32
    report = json.loads((out / "results" / "skills.json").read_text())
    names = [r["name"] for r in report["results"]]
    trained = (out / "tracker" / "imitation_universal.npz", out / "mixer" / "mixer.npz")
    mixer = load_mixer(*trained, out / "ball_control" / "ball_control.npz")
    assert mixer is not None and mixer.manifest["provenance"]["balls"] >= 32
    # The mixer learned over the pipeline's residual: with another (the shipped one), it is not played.
    assert load_mixer(*trained) is None
    assert names == [
        "ours: skill + universal, mixer",
        "commanded skill only (no mixer)",
        "ET: explicit transitions",
        "ASE-style: universal only",
        "commanded skill, analytic ball control",
        "whole-body controller",
    ]
    for r in report["results"]:
        assert r["training_balls"]["balls"] == 12 and r["hard_balls"]["balls"] == 12
    # Interrupted or not, a second call finds every stage done and changes nothing.
    before = (out / "results" / "skills.json").read_bytes()
    again = skill_level(out, **sizes)
    assert again == json.loads(json.dumps(log, default=str))
    assert (out / "results" / "skills.json").read_bytes() == before


def test_the_skill_level_command_is_on_the_command_line() -> None:
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[2]
    out = subprocess.run(
        [sys.executable, "-m", "training", "skill-level", "--help"], cwd=root, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    assert "--mixer-balls" in out.stdout and "--install" in out.stdout


def test_evaluate_skills_in_two_processes_reports_what_one_does(tmp_path: Path, monkeypatch) -> None:
    """Rows evaluated side by side (--jobs 2) see the same balls and give the same report, row order
    kept; only the wall-clock times differ."""
    from training.commands.evaluate import evaluate_skills

    monkeypatch.chdir(Path(__file__).resolve().parents[2])

    def report(jobs: int) -> list:
        evaluate_skills([], 4, 3, 0, tmp_path / str(jobs), Path("presets/motions"), sheets=False, jobs=jobs)
        rows = json.loads((tmp_path / str(jobs) / "skills.json").read_text())["results"]
        for r in rows:
            for key in ("training_balls", "hard_balls"):
                r[key].pop("wall_s")
        return rows

    one, two = report(1), report(2)
    assert [r["name"] for r in two] == [r["name"] for r in one] and len(one) == 6
    assert two == one
