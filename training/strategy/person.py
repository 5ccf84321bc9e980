"""`python -m training evaluate-person`: the agent fine-tuned from play against a person (paper §7.3,
Table 5) -> docs/results/person.md and person.json.

The person is the scripted stand-in (`collect.STAND_IN`: a floating paddle planned with a club player's
reaction time, reach, footwork, racket speed and aim noise, choosing shots as people do). Fine-tuning is
the strategy's iterative behaviour cloning started from the initial bundle against it
(`python -m training strategy --init BUNDLE --opponent person-stand-in --iterations 1`: two rounds of
play and fit): competitive keeps the points the agent won, cooperative the agent's shots the person
returned. Each policy is measured against the stand-in: the agent's win rate over matches, and the
person's average hits (legal returns per rally) over cooperative rallies.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from sim_backend.io.atomic import atomic_write
from training.strategy.collect import STAND_IN
from training.strategy.evaluate import play_row

PAPER = {"initial": (0.64, 4.04), "competitive": (0.78, None), "cooperative": (None, 5.34)}


def evaluate_person(policies: dict[str, str], points: int, rallies: int, out: Path, seed: int = 70_000,
                    jobs: int = 2, runs: dict[str, str] | None = None) -> dict:  # fmt: skip
    """Table 5 for `policies` (row name -> strategy bundle or name), written to `out`/person.md and .json."""
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    rows = []
    for name, strategy in policies.items():
        comp, _ = play_row(strategy, STAND_IN, "competitive", points, seed, jobs)
        coop, _ = play_row(strategy, STAND_IN, "cooperative", rallies, seed, jobs)
        row = {"policy": name, "strategy": strategy, "win_rate": comp["win_rate"], "win_rate_se": comp["win_rate_se"],
               "points": comp["decided"], "person_hits": coop["opponent_returns"], "rallies": coop["points"],
               "rally_rounds": coop["rally_rounds"]}  # fmt: skip
        rows.append(row)
        print(json.dumps(row), flush=True)
    report = {"opponent": STAND_IN, "points_per_row": points, "rallies_per_row": rallies, "rows": rows,
              "runs": runs or {}, "wall_s": round(time.time() - t0, 1)}  # fmt: skip
    with atomic_write(out / "person.json") as tmp:
        tmp.write_text(json.dumps(report, indent=1))
    with atomic_write(out / "person.md") as tmp:
        tmp.write_text(markdown(report))
    return report


def markdown(report: dict) -> str:
    lines = [
        "# The agent against a person: fine-tuning from person play (paper §7.3, Table 5)",
        "",
        "Written by `python -m training evaluate-person` (training/strategy/person.py). The person is the "
        "scripted stand-in `person-stand-in`: the analytic planner's floating paddle with a club player's "
        "limits (reaction 0.24 s after the agent's stroke, reach 0.8 m, a bounded footwork speed, racket at "
        "most 18 m/s: sim_backend/players/limits.py, sources there) and the floating paddle's aim noise (face "
        "0.03 rad, speed 2 %), choosing its shots with the human-like strategy (match statistics, "
        "docs/strategy.md). The agent is a floating paddle with the same limits. Win rate: the agent's points "
        "won of points decided over matches (± one standard error); person's hits: the stand-in's legal "
        f"returns per cooperative rally (capped at 60 s). At least {report['points_per_row']} points and "
        f"{report['rallies_per_row']} rallies per row.",
        "",
        "| policy | win rate against the person | points | person's hits per rally | rallies | rally rounds | paper (win rate, hits) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in report["rows"]:
        paper = PAPER.get(r["policy"], (None, None))
        shown = ", ".join("-" if v is None else f"{v:.2f}" for v in paper)
        lines.append(
            f"| {r['policy']} | {r['win_rate']:.3f} ± {r['win_rate_se']:.3f} | {r['points']} | "
            f"{r['person_hits']:.2f} | {r['rallies']} | {r['rally_rounds']:.2f} | {shown} |"
        )
    if report["runs"]:
        lines += [
            "",
            "Fine-tuning runs (each: the initial bundle's play, a fit, the fitted policy's play, a fit):",
            "",
        ]
        lines += [f"- {name}: `{command}`" for name, command in report["runs"].items()]
    lines += ["", f"Wall clock: {report['wall_s']:.0f} s.", ""]
    return "\n".join(lines)
