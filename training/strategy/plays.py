"""`python -m training strategy-from-plays`: a strategy fitted on recorded play against a person (paper §7.3).

A match with a person player (a pose file, a Blender object, Play Live) keeps the agent's decisions in its
recording (sim_backend.strategy.decisions). This labels them from the recording's events as iterative
behaviour cloning does (training/strategy/collect.py `label`: competitive keeps the points the agent won,
cooperative the agent's shots the person returned), fits the CVAE on the kept ones and exports the bundle:
one round of fine-tuning from the person's own play; playing the new bundle against the person again and
fitting on that play is the next round.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from sim_backend.io.atomic import atomic_write
from sim_backend.io.recording import load_recording
from sim_backend.strategy.decisions import from_meta
from training.provenance import git_commit, launch_command
from training.strategy.collect import GameResult, label, summarize
from training.strategy.cvae import CvaeConfig, export, fit


def results_of(path: str | Path, cooperative: bool) -> list[GameResult]:
    """The labelled decisions of each choosing player in a recording (SystemExit when it kept none)."""
    rec = load_recording(path)
    kept = rec.meta.get("decisions")
    if not kept:
        raise SystemExit(
            f"error: {path} keeps no decisions: only play against a person (or simulate(record_decisions=True)) does"
        )
    return [label(rec.events, from_meta(rows), int(side), cooperative) for side, rows in kept.items()]


def fit_from_plays(
    recordings: list[str], goal: str, out: Path, seed: int = 0, steps: int = CvaeConfig.steps
) -> dict:
    """Fit and export `out`/strategy.npz from the recordings' kept decisions; returns the summary."""
    if goal not in ("competitive", "cooperative"):
        raise SystemExit(f"error: --goal must be competitive or cooperative, got {goal!r}")
    t0 = time.time()
    cooperative = goal == "cooperative"
    results = [r for path in recordings for r in results_of(path, cooperative)]
    obs = np.concatenate([r.obs[r.good] for r in results])
    act = np.concatenate([r.actions[r.good] for r in results])
    if len(obs) < 2:
        raise SystemExit(
            f"error: the recordings keep {len(obs)} demonstrations for a {goal} fit; at least 2 are needed"
        )
    model, losses = fit(obs, act, replace(CvaeConfig(), seed=seed, steps=steps))
    out.mkdir(parents=True, exist_ok=True)
    meta = {"goal": goal, "opponent": "recorded person play", "recordings": [str(p) for p in recordings],
            "demonstrations": len(obs), "command": launch_command(), "commit": git_commit()}  # fmt: skip
    export(model, out / "strategy.npz", meta)
    summary = summarize(results, cooperative) | {"demonstrations": int(len(obs)), "loss": losses,
                                                 "recordings": meta["recordings"], "wall_s": round(time.time() - t0, 1)}  # fmt: skip
    with atomic_write(out / "summary.json") as tmp:
        tmp.write_text(json.dumps(summary, indent=1))
    return summary
