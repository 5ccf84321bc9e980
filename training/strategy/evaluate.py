"""`python -m training evaluate-strategy`: the strategy level's tables and figures (paper Tables 3-4,
Figs. 6-7) -> docs/results/strategy.md and strategy.json.

Table 3: each strategy against the random and the human-like opponent, floating players with human limits:
win rate (competitive) and average rally rounds (cooperative: legal returns per rally after the serve).
Table 4: learned strategies head to head. Per row the skills' and the landing zones' entropy (bits; zones:
the far half in 3 x 3 thirds), Fig. 6 (skills chosen) and Fig. 7 (landings) as PNGs, and the win rate per
iteration of the training runs given.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from sim_backend.io.atomic import atomic_write
from sim_backend.skill.catalog import SKILL_LABELS, SKILLS
from sim_backend.world.dimensions import TABLE
from training.strategy.collect import EXPLORE, GameResult, Matchup, play_points, summarize
from training.strategy.figures import curve, heatmap, skill_histogram


def entropy_bits(counts: np.ndarray) -> float:
    p = np.asarray(counts, float)
    p = p[p > 0] / max(p.sum(), 1e-12)
    return float(-(p * np.log2(p)).sum()) if len(p) else 0.0


def zone_counts(landed_own: np.ndarray) -> np.ndarray:
    """Landings (hitter's frame) per third of depth and of width on the far half."""
    pts = np.asarray(landed_own, float).reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(1)]
    i = np.clip((pts[:, 0] / (TABLE.half_length_m / 3)).astype(int), 0, 2)
    j = np.clip(((pts[:, 1] + TABLE.half_width_m) / (2 * TABLE.half_width_m / 3)).astype(int), 0, 2)
    return np.bincount(i * 3 + j, minlength=9)


def play_row(
    learner: str, opponent: str, goal: str, points: int, seed: int, jobs: int, players: str = "floating"
) -> tuple[dict, list[GameResult]]:
    """Play at least `points` points (rallies) of `learner` against `opponent`; its summary and games."""
    matchup = Matchup(learner, opponent, goal, players)
    results, _ = play_points(matchup, points, seed, jobs)
    s = summarize(results, goal == "cooperative")
    skills = np.array([SKILLS.index(x) for r in results for x in r.skills], int)
    landed = np.array(
        [(np.nan, np.nan) if x is None else x for r in results for x in r.landed], float
    ).reshape(-1, 2)
    s |= {
        "skill_share": {k: float(v) for k, v in zip(SKILLS, np.bincount(skills, minlength=5) / max(1, len(skills)), strict=True)},
        "skill_entropy_bits": entropy_bits(np.bincount(skills, minlength=5)),
        "zone_entropy_bits": entropy_bits(zone_counts(landed)),
        "hits_per_point": float(np.mean([p["hits"] for r in results for p in r.points])),
    }  # fmt: skip
    return s, results


def parse_pairs(items: list[str], flag: str) -> dict[str, str]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name or not value:
            raise SystemExit(f"error: {flag} takes NAME=VALUE, got {item!r}")
        out[name] = value
    return out


def default_rows() -> tuple[dict[str, str], dict[str, str]]:
    """The shipped learned strategies and the RL baselines (presets/controllers/experimental/) beside random
    and human-like."""
    from sim_backend.strategy.registry import PRESET_DIR

    comp, coop = {}, {}
    for rows, goal in ((comp, "competitive"), (coop, "cooperative")):
        ours, rl = (
            PRESET_DIR / f"strategy_{goal}.npz",
            PRESET_DIR / "experimental" / f"strategy_{goal}_rl.npz",
        )
        if ours.exists():
            rows["ours"] = str(ours)
        if rl.exists():
            rows["rl"] = str(rl)
        rows["random"] = "random"
    comp["human-like"] = "human-like"
    # Cooperative: random actions over the whole action space (Algorithm 1's iteration 0; the "random play"
    # a learned strategy is measured against) beside random play's own safe cooperative targets.
    coop["random actions"] = EXPLORE
    return comp, coop


def evaluate(
    competitive: dict[str, str],
    cooperative: dict[str, str],
    opponents: list[str],
    points: int,
    out: Path,
    runs: dict[str, Path] | None = None,
    coop_points: int | None = None,
    seed: int = 50_000,
    jobs: int = 2,
    head_to_head: list[tuple[str, str]] | None = None,
    players: str = "floating",
) -> dict:
    """The tables: `competitive` / `cooperative` map a row name to a strategy (name or bundle path)."""
    out.mkdir(parents=True, exist_ok=True)
    fig_dir = out / ("strategy" if players == "floating" else f"strategy_{players}")
    coop_points = points if coop_points is None else coop_points
    label = "floating, human limits" if players == "floating" else "humanoids on the whole-body controller"
    report: dict = {"points_per_row": points, "rallies_per_row": coop_points, "players": label,
                    "figures": fig_dir.name, "table3": [], "table4": []}  # fmt: skip
    t0 = time.time()
    for goal, rows in (("competitive", competitive), ("cooperative", cooperative)):
        for name, strategy in rows.items():
            for opp in opponents:
                n = points if goal == "competitive" else coop_points
                s, results = play_row(strategy, opp, goal, n, seed, jobs, players)
                s |= {"goal": goal, "strategy": name, "opponent": opp}
                report["table3"].append(s)
                print(json.dumps({k: v for k, v in s.items() if k != "skill_share"}), flush=True)
                tag = f"{goal}_{name}_vs_{opp}".replace("/", "_").replace(" ", "_")
                skills = np.array([SKILLS.index(x) for r in results for x in r.skills], int)
                landed = np.array([(np.nan, np.nan) if x is None else x for r in results for x in r.landed],
                                  float).reshape(-1, 2)  # fmt: skip
                skill_histogram(skills, fig_dir / f"skills_{tag}.png", f"{name} ({goal}) vs {opp}: skills")
                heatmap(landed, fig_dir / f"landing_{tag}.png", f"{name} ({goal}) vs {opp}")
    for a, b in head_to_head or []:
        s, _ = play_row(competitive[a], competitive[b], "competitive", points, seed, jobs, players)
        s |= {"strategy": a, "opponent": b}
        report["table4"].append(s)
        print(json.dumps({k: v for k, v in s.items() if k != "skill_share"}), flush=True)
    if runs:
        lines = {}
        for name, run in runs.items():
            rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if x.strip()]
            key = "win_rate" if "competitive" in name else "rally_rounds"
            lines[name] = [(r["iteration"], r[key]) for r in rows]
            report.setdefault("iterations", {})[name] = lines[name]
        curve({k: v for k, v in lines.items() if "competitive" in k}, fig_dir / "win_rate_per_iteration.png",
              "win rate of the iteration's policy", "competitive: win rate per iteration")  # fmt: skip
        coop = {k: v for k, v in lines.items() if "cooperative" in k}
        if coop:
            curve(coop, fig_dir / "rounds_per_iteration.png", "legal returns per rally",
                  "cooperative: rally rounds per iteration")  # fmt: skip
    report["wall_s"] = round(time.time() - t0, 1)
    name = "strategy" if players == "floating" else f"strategy_{players}"
    with atomic_write(out / f"{name}.json") as tmp:
        tmp.write_text(json.dumps(report, indent=1))
    with atomic_write(out / f"{name}.md") as tmp:
        tmp.write_text(markdown(report))
    return report


def markdown(report: dict) -> str:
    n = report["points_per_row"]
    lines = [
        "# Strategy level: results",
        "",
        f"Written by `python -m training evaluate-strategy`. Players: {report['players']} "
        + (
            "(sim_backend/players/limits.py); "
            if report["players"].startswith("floating")
            else "(sim_backend/wbc); "
        )
        + "at least "
        f"{n} points (competitive) or {report['rallies_per_row']} rallies (cooperative) per row, in the product's "
        "match loop (`simulate`, the referee and rules, cooperative rallies capped at 60 s). Win rate: "
        "points won of points decided (± one standard error). Rally rounds: legal returns per rally after the "
        "serve. Entropies in bits (skills: 5, max 2.32; landing zones: the far half in 3 x 3 thirds, max 3.17).",
        "",
        "## Table 3: against the random and the human-like opponent",
        "",
        "| goal | strategy | opponent | points (rallies) | win rate | rally rounds | hits / point | skill entropy | zone entropy |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["table3"]:
        lines.append(
            f"| {r['goal']} | {r['strategy']} | {r['opponent']} | {r['decided']} | "
            f"{r['win_rate']:.3f} ± {r['win_rate_se']:.3f} | {r['rally_rounds']:.2f} | {r['hits_per_point']:.2f} | "
            f"{r['skill_entropy_bits']:.2f} | {r['zone_entropy_bits']:.2f} |"
        )
    if report["table4"]:
        lines += ["", "## Table 4: head to head (competitive)", "", "| strategy | opponent | points | win rate |",
                  "|---|---|---|---|"]  # fmt: skip
        for r in report["table4"]:
            lines.append(
                f"| {r['strategy']} | {r['opponent']} | {r['decided']} | {r['win_rate']:.3f} ± {r['win_rate_se']:.3f} |"
            )
    lines += ["", "## Skills chosen (Fig. 6), share of shots", "",
              "| goal | strategy | opponent | " + " | ".join(SKILL_LABELS[s][0] for s in SKILLS) + " |",
              "|---|---|---|" + "---|" * len(SKILLS)]  # fmt: skip
    for r in report["table3"]:
        lines.append(f"| {r['goal']} | {r['strategy']} | {r['opponent']} | "
                     + " | ".join(f"{r['skill_share'][s]:.2f}" for s in SKILLS) + " |")  # fmt: skip
    lines += ["", f"Figures in `{report.get('figures', 'strategy')}/`: `skills_*.png` (Fig. 6), `landing_*.png` (Fig. 7, seen from behind the hitter), "
              "`win_rate_per_iteration.png`, `rounds_per_iteration.png`.", ""]  # fmt: skip
    if "iterations" in report:
        lines += ["## Per iteration (training runs)", ""]
        for name, pts in report["iterations"].items():
            lines.append(f"- {name}: " + ", ".join(f"{i}: {v:.3f}" for i, v in pts))
        lines.append("")
    lines.append(f"Wall clock: {report['wall_s']:.0f} s.")
    return "\n".join(lines) + "\n"
