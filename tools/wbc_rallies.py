"""Rallies on the whole-body controller, measured as the user sees them: `simulate --mode rally` with
humanoids on `--controller wbc`, against each other and against a floating paddle. Prints a JSON summary
per pairing (valid returns per rally, landing error, voids and their reasons, real-time factor) and
writes it to docs/results/rallies.json; docs/results/rallies.md quotes it.

    .venv/bin/python tools/wbc_rallies.py [--points 10] [--seed 11]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim_backend.io.atomic import atomic_write  # noqa: E402
from sim_backend.match.loop import simulate  # noqa: E402
from sim_backend.settings import WBC_CONTROLLER, MatchSettings, PlayerSpec  # noqa: E402


def measure(players: tuple[PlayerSpec, PlayerSpec], points: int, seed: int, out: Path | None) -> dict:
    start = time.perf_counter()
    rec = simulate(MatchSettings(mode="rally", points=points, seed=seed, players=players))
    wall = time.perf_counter() - start
    if out is not None:
        from sim_backend.io.recording import save_recording

        save_recording(rec, out)
    rallies, hits, errors = [], 0, []
    voids = []
    for e in rec.events:
        if e["kind"] == "serve":
            hits = 0
        elif e["kind"] == "hit":
            hits += 1
        elif e["kind"] == "point":
            rallies.append(max(hits - 1, 0))  # returns: hits after the serve
        elif e["kind"] == "void":
            voids.append(e.get("reason", ""))
    for e in rec.events:
        if e["kind"] == "hit" and e.get("target") is not None:
            land = next((b for b in rec.events if b["kind"] == "bounce" and b["t"] > e["t"]), None)
            if land is not None and land["side"] == 1 - e["player"]:  # landed on the opponent's half
                errors.append(math.hypot(land["pos"][0] - e["target"][0], land["pos"][1] - e["target"][1]))
    return {
        "players": [f"{p.kind}{'/' + p.controller if p.kind == 'humanoid' else ''}" for p in players],
        "points": len(rallies),
        "returns_per_rally": round(float(np.mean(rallies)), 2) if rallies else None,
        "returns": rallies,
        "landing_error_m_median": round(float(np.median(errors)), 3) if errors else None,
        "voids": voids,
        "simulated_s": round(rec.duration_s, 1),
        "wall_s": round(wall, 1),
        "real_time_factor": round(rec.duration_s / wall, 2),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--out", default=str(ROOT / "docs" / "results" / "rallies.json"))
    args = ap.parse_args()
    wbc = PlayerSpec(kind="humanoid", controller=WBC_CONTROLLER)
    result = {
        "command": f"python tools/wbc_rallies.py --points {args.points} --seed {args.seed}",
        "humanoid_vs_humanoid": measure((wbc, wbc), args.points, args.seed, Path("/tmp/wbc_hh.npz")),
        "humanoid_vs_floating": measure((wbc, PlayerSpec()), args.points, args.seed, Path("/tmp/wbc_hf.npz")),
    }
    text = json.dumps(result, indent=1)
    print(text)
    with atomic_write(Path(args.out)) as tmp:
        tmp.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
