"""Iterative behaviour cloning (the paper's Algorithm 1): iteration 0 plays random actions; every
iteration keeps the learner's demonstrations that won the point (competitive) or that the opponent returned
(cooperative), fits the CVAE on them (with the previous iteration's) and plays the next iteration with the
new decoder. Each iteration's data, bundle, summary and figures stay in its folder; a run resumes from the
last finished iteration.

    python -m training strategy --goal competitive --opponent random --players floating --out DIR
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from sim_backend.io.atomic import atomic_write
from sim_backend.skill.catalog import SKILLS
from training.provenance import git_commit, launch_command
from training.strategy.collect import EXPLORE, GameResult, Matchup, play_points, summarize
from training.strategy.cvae import CvaeConfig, export, fit
from training.strategy.figures import heatmap, skill_histogram

GOALS = ("competitive", "cooperative")


@dataclass(frozen=True)
class IbcConfig:
    goal: str = "competitive"
    opponent: str = "random"
    players: str = "floating"
    iterations: int = 5  # fits after iteration 0's random play
    points: int = 1500  # points (competitive) or rallies (cooperative) per iteration
    window: int = 2  # iterations whose demonstrations each fit uses (this one and the one before)
    # Competitive: a won point's shot k shots before its last is drawn with weight credit ** k (1: every
    # shot of a won point alike, the plain filter; below 1 the shots that won it count most).
    credit: float = 0.7
    temperature: float = 1.0
    jobs: int = 2
    seed: int = 0
    points_per_game: int = 40
    max_rally_s: float = 60.0
    cvae_steps: int = CvaeConfig.steps
    # A strategy bundle that plays iteration 0 instead of random actions: fine-tuning it (issue 17 item 4:
    # from play against a person, `--opponent person-stand-in`).
    init: str = ""

    def check(self) -> None:
        if self.goal not in GOALS:
            raise SystemExit(f"error: --goal must be one of {', '.join(GOALS)}, got {self.goal!r}")
        if self.players not in ("floating", "humanoid"):
            raise SystemExit(f"error: --players must be floating or humanoid, got {self.players!r}")
        if self.iterations < 0 or self.points < 1 or (self.iterations == 0 and not self.init):
            raise SystemExit("error: --iterations must be positive (0 with --init) and --points positive")
        if self.init and not Path(self.init).is_file():
            raise SystemExit(f"error: --init {self.init!r} is not a strategy bundle file")


def _save_iteration(folder: Path, results: list[GameResult], summary: dict) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    obs = np.concatenate([r.obs for r in results])
    act = np.concatenate([r.actions for r in results])
    good = np.concatenate([r.good for r in results])
    skills = np.array([SKILLS.index(s) for r in results for s in r.skills], int)
    landed = np.array(
        [(np.nan, np.nan) if x is None else x for r in results for x in r.landed], float
    ).reshape(-1, 2)
    from_end = np.concatenate([r.from_end for r in results])
    with atomic_write(folder / "data.npz", suffix=".tmp.npz") as tmp:
        np.savez(tmp, obs=obs, actions=act, good=good, skills=skills, landed=landed, from_end=from_end)
    with atomic_write(folder / "summary.json") as tmp:
        tmp.write_text(json.dumps(summary, indent=1))
    skill_histogram(skills, folder / "skills.png", f"{folder.parent.name} {folder.name}: skills played")
    heatmap(landed, folder / "landing.png", f"{folder.parent.name} {folder.name}: landings")


def _load(folder: Path) -> dict:
    with np.load(folder / "data.npz") as z:
        return {k: z[k] for k in z.files}


def run(config: IbcConfig, out: Path) -> dict:
    """Run (or resume) iterative behaviour cloning into `out`; returns the per-iteration summaries."""
    config.check()
    out.mkdir(parents=True, exist_ok=True)
    state_path = out / "state.json"
    log_path = out / "metrics.jsonl"
    if state_path.exists():
        saved = json.loads(state_path.read_text())
        if saved["config"] != asdict(config):
            raise SystemExit(f"error: {out} holds a run with other settings: {saved['config']}")
    else:
        saved = {"config": asdict(config), "done": -1, "command": launch_command(), "commit": git_commit()}
    cooperative = config.goal == "cooperative"
    for it in range(saved["done"] + 1, config.iterations + 1):
        t0 = time.time()
        folder = out / f"iter_{it:02d}"
        learner = (config.init or EXPLORE) if it == 0 else str(out / f"iter_{it - 1:02d}" / "strategy.npz")
        matchup = Matchup(learner, config.opponent, config.goal, config.players, config.temperature,
                          config.points_per_game, config.max_rally_s)  # fmt: skip
        results, seeds = play_points(
            matchup, config.points, config.seed * 1_000_003 + it * 10_007, config.jobs
        )
        first = config.init or "random actions"
        summary = summarize(results, cooperative) | {"iteration": it, "learner": first if it == 0
                                                      else f"iter_{it - 1:02d}", "games": len(seeds)}  # fmt: skip
        _save_iteration(folder, results, summary)
        # Demonstrations: this iteration's kept shots and those of the `window - 1` before.
        data = [_load(out / f"iter_{k:02d}") for k in range(max(0, it - config.window + 1), it + 1)]
        obs = np.concatenate([d["obs"][d["good"]] for d in data])
        act = np.concatenate([d["actions"][d["good"]] for d in data])
        weights = None
        if not cooperative and config.credit != 1.0:
            weights = np.concatenate([config.credit ** d["from_end"][d["good"]] for d in data])
        model, losses = fit(
            obs, act, replace(CvaeConfig(), seed=config.seed + it, steps=config.cvae_steps), weights
        )
        meta = {"goal": config.goal, "opponent": config.opponent, "players": config.players, "iteration": it,
                "demonstrations": len(obs), "command": saved["command"], "commit": saved["commit"]}  # fmt: skip
        export(model, folder / "strategy.npz", meta)
        summary |= {"demonstrations": int(len(obs)), "loss": losses, "wall_s": round(time.time() - t0, 1)}
        with atomic_write(folder / "summary.json") as tmp:
            tmp.write_text(json.dumps(summary, indent=1))
        with open(log_path, "a") as f:
            f.write(json.dumps(summary) + "\n")
        saved["done"] = it
        with atomic_write(state_path) as tmp:
            tmp.write_text(json.dumps(saved, indent=1))
        print(json.dumps(summary), flush=True)
    final = out / f"iter_{config.iterations:02d}" / "strategy.npz"
    rows = [json.loads(line) for line in log_path.read_text().splitlines() if line.strip()]
    return {"bundle": str(final), "iterations": rows}
