"""Skill-runtime benchmark: drill balls per second of one humanoid, with and without the face loop and
the mixer, measured in the same run; writes the "Skill runtime" section of docs/benchmarks.md.

    .venv/bin/python bench/skills.py            # 150 balls per row, about 2 minutes on 2 cores
    .venv/bin/python bench/skills.py --balls 20 # to check the script

The drill is training/drill.py's (the evaluation's and the bandit learners' loop): the
shipped tracker, the 1.2 kHz ball world, 240 Hz body steps, the controller at 30 Hz. The ratios
against the first row are the figures; the machine is shared, so absolute rates are context.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sections import write_section  # noqa: E402

import training  # noqa: E402, F401  (torch's import order; see docs/decisions.md)
from sim_backend.ballistics.launcher import LaunchSpec  # noqa: E402
from sim_backend.skill.controller import SkillController  # noqa: E402
from sim_backend.skill.loaders import load_ball_control, load_controller, load_mixer  # noqa: E402
from sim_backend.skill.reference import StrokeLibrary  # noqa: E402
from sim_backend.world.humanoid import PlayerConfig  # noqa: E402
from training.drill import run_drill  # noqa: E402


def rate(balls: int, face_loop: bool, mixer: bool, seed: int = 0) -> float:
    """Drill balls per second (the same balls for every row: one seed)."""
    policy, library = load_controller(None), StrokeLibrary.load()
    mix = load_mixer(None) if mixer else None
    if mixer and mix is None:
        raise SystemExit("error: no shipped mixer tied to the shipped tracker and residual")
    residual = load_ball_control(None)

    def make(group, physics):
        kw = {} if face_loop else {"face_loop": None}
        c = SkillController(policy, library, physics, 0, group.world.players[0], 0.0, mixer=mix, **kw)
        c.ball_policy = residual
        return c

    start = time.perf_counter()
    run_drill(PlayerConfig(), make, balls, LaunchSpec(), seed=seed)
    return balls / (time.perf_counter() - start)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--balls", type=int, default=150)
    args = parser.parse_args()
    rows = []
    base = None
    for label, face, mix in (
        ("commanded skill, no face loop", False, False),
        ("commanded skill, face loop (shipped)", True, False),
        ("mixer (two tracks), face loop (shipped)", True, True),
    ):
        r = rate(args.balls, face, mix)
        base = base or r
        rows.append(f"| {label} | {args.balls} | {r:.1f} | {r / base:.2f} |")
        print(rows[-1], flush=True)
    doc = write_section(
        "skills",
        [
            "## Skill runtime (drill balls per second, one humanoid)",
            "",
            f"Made by `.venv/bin/python bench/skills.py` (Python {platform.python_version()}, "
            f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, shared): the evaluation's "
            "drill with the shipped tracker and residual, the same balls for every row.",
            "",
            "| controller | balls | balls/s | against the first row |",
            "|---|---|---|---|",
            *rows,
        ],
    )
    print(f"wrote {doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
