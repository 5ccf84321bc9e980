"""`python -m training skill-level`: the whole skill level from scratch, in stages that resume.

1. tracker, clip mode: the universal tracking policy on every stroke and footwork clip
   (reference state initialisation, velocity feed-forward PD, tracking + style rewards);
2. tracker, sequence mode: the same run continued on chained, shifted and rotated clips, as the
   runtime plays them;
3. ball control: the residual on the analytic stroke choice, in the drill;
4. mixer: the joint-wise blend of the commanded and the universal stroke, in the drill;
5. evaluate-skills: the drill's report for ours and the baselines, and without the residual;
6. with --install: the tracker (and the residual and the mixer, where the drill says they help)
   copied into presets/controllers/, the report into docs/results/.

Each stage runs in its own directory under `--out` and resumes from its checkpoint; a finished
stage leaves a `done.json` and is skipped on the next call, so an interrupted pipeline is re-run
with the same command. At the defaults it takes about 3 h on two CPU cores (the face loop slows the drill stages).
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path

from sim_backend.io.atomic import atomic_write
from training.provenance import repo_relative


def _stage(out: Path, name: str, run) -> dict:
    done = out / name / "done.json"
    if done.exists():
        print(f"[skill-level] {name}: done earlier, skipped", file=sys.stderr, flush=True)
        return json.loads(done.read_text())
    print(f"[skill-level] {name}: starting", file=sys.stderr, flush=True)
    start = time.perf_counter()
    result = run()
    result = {"result": result, "wall_s": round(time.perf_counter() - start, 1)}
    done.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(done) as tmp:
        tmp.write_text(json.dumps(result, indent=1, default=str))
    return result


def skill_level(
    out: Path,
    clip_samples: int = 4_000_000,
    sequence_samples: int = 2_000_000,
    balls: int = 12_288,
    eval_balls: int = 1000,
    install: bool = False,
    motions: Path = Path("presets/motions"),
    envs: int = 64,
    mixer_balls: int = 12_288,
    sheets: bool = True,
    jobs: int = 2,
) -> dict:
    from training.commands.bandits import ball_control, mixer
    from training.commands.evaluate import evaluate_skills
    from training.commands.imitate import imitate
    from training.evaluation.report import ROW_ANALYTIC, ROW_COMMANDED, ROW_OURS

    out.mkdir(parents=True, exist_ok=True)
    tracker_dir = out / "tracker"
    common = ["style_lr=2e-5", "gradient_penalty=10", "env.paddle_weight=0.2"]
    log = {}
    log["tracker_clips"] = _stage(
        out,
        "tracker_clips",
        lambda: imitate("universal", clip_samples, tracker_dir, envs, 0, motions, common),
    )
    log["tracker_sequence"] = _stage(
        out,
        "tracker_sequence",
        lambda: imitate(
            "universal",
            clip_samples + sequence_samples,
            tracker_dir,
            envs,
            0,
            motions,
            [*common, "env.sequence=true"],
        ),
    )
    tracker = tracker_dir / "imitation_universal.npz"
    ball_dir = out / "ball_control"
    log["ball_control"] = _stage(out, "ball_control", lambda: ball_control(balls, tracker, ball_dir, 0))
    ball = ball_dir / "ball_control.npz"
    mixer_dir = out / "mixer"
    log["mixer"] = _stage(out, "mixer", lambda: mixer(mixer_balls, tracker, mixer_dir, 0, ball))
    mix = mixer_dir / "mixer.npz"
    results = out / "results"
    log["evaluate"] = _stage(
        out,
        "evaluate",
        lambda: evaluate_skills(
            [], eval_balls, eval_balls, 0, results, motions, tracker, ball, mix, sheets, jobs
        ),
    )
    if install:
        # The residual and the mixer ship only where the drill says they help (more good returns, then
        # more contacts) against the row without them.
        report = {
            r["name"]: r["training_balls"]
            for r in json.loads((results / "skills.json").read_text())["results"]
        }

        def score(name: str) -> tuple:
            r = report.get(name)
            return (-1, -1) if r is None else (r["good_returns"], r["paddle_contacts"])

        presets = Path(__file__).resolve().parents[1] / "presets" / "controllers"
        copies = [(tracker, presets / "tracker.npz")]
        residual_wins = score(ROW_COMMANDED) > score(ROW_ANALYTIC)
        for wins, src, dst in (
            (residual_wins, ball, presets / "ball_control.npz"),
            # (the mixer learned over this residual: without it, it would not be played)
            (residual_wins and score(ROW_OURS) > score(ROW_COMMANDED), mix, presets / "mixer.npz"),
        ):
            if wins:
                copies.append((src, dst))
            else:
                dst.unlink(missing_ok=True)
        docs = Path(__file__).resolve().parents[1] / "docs" / "results"
        copies += [
            (results / n, docs / n)
            for n in (
                "skills.json",
                "skills.md",
                "humanoid_strokes.png",
                "humanoid_rally.png",
                "mixer_blend.png",
            )
            if (results / n).exists()
        ]
        for src, dst in copies:
            with atomic_write(dst) as tmp:
                shutil.copyfile(src, tmp)
        log["installed"] = [repo_relative(d) for _, d in copies]
    return log
