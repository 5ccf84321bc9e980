"""Play every stroke clip of the library in place with the whole-body controller and print, per skill,
what docs/wbc.md tabulates: falls, foot slide, the paddle at the exact contact step against the clip's,
and how often the QP needed its torque limits dropped.

    .venv/bin/python tools/wbc_clips.py [GLOB]            # default: every stroke clip (~3 min on one core)
    .venv/bin/python tools/wbc_clips.py --feasible [GLOB] # the clips of presets/motions_feasible

The authored push clips are played 10 cm further from the table than authored: where they were authored
their thighs are 2-7 cm inside the (now solid) table's edge (the feasible library's already are).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim_backend.skill.motion_clip import load_clip  # noqa: E402
from sim_backend.wbc.clip_play import play_clip  # noqa: E402
from sim_backend.wbc.track import ClipKinematics  # noqa: E402
from sim_backend.world.humanoid import PlayerConfig  # noqa: E402

PUSH_SHIFT = (-0.1, 0.0, 0.0)


def main(*args: str) -> None:
    feasible = "--feasible" in args
    pattern = next((a for a in args if not a.startswith("--")), "*_[0-9][0-9]")
    kin = ClipKinematics(PlayerConfig())
    by_skill: dict[str, list] = {}
    folder = ROOT / "presets" / ("motions_feasible" if feasible else "motions")
    for path in sorted(folder.glob(f"{pattern}.npz")):
        shift = PUSH_SHIFT if "push" in path.name and not feasible else (0.0, 0.0, 0.0)
        r = play_clip(load_clip(path), kin=kin, shift=shift)
        by_skill.setdefault(r.skill, []).append(r)
        print(f"{path.stem}: paddle {100 * r.paddle_error_m:.2f} cm, {r.face_error_deg:.1f} deg, "
              f"{r.velocity_error_mps:.2f} m/s; slide {100 * r.foot_slide_m:.1f} cm; fell {r.fell}", flush=True)  # fmt: skip
    print("| skill | clips | falls | feet slide > 5 cm | paddle at the contact step, median cm (p90) | face, median deg "
          "| velocity error, median m/s | steps solved without the torque limits |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for skill, rs in by_skill.items():
        e = np.array([r.paddle_error_m for r in rs]) * 100
        drops = sum(r.statuses.get("torque limits dropped", 0) for r in rs) / sum(r.steps for r in rs)
        print(f"| {skill} | {len(rs)} | {sum(r.fell for r in rs)} | {sum(r.foot_slide_m > 0.05 for r in rs)} | "
              f"{np.median(e):.2f} ({np.percentile(e, 90):.2f}) | {np.median([r.face_error_deg for r in rs]):.1f} | "
              f"{np.median([r.velocity_error_mps for r in rs]):.2f} | {100 * drops:.1f} % |")  # fmt: skip


if __name__ == "__main__":
    main(*sys.argv[1:])
