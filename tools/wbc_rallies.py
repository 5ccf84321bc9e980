"""Rallies on the whole-body controller, measured as the user sees them: `simulate --mode rally` with
humanoids on `--controller wbc`, against each other and against a floating paddle. Prints a JSON summary
per pairing (valid returns per rally, landing error, voids and their reasons, real-time factor, why each
rally ended and how the strokes met their goals by the steps taken for them) and writes it to
docs/results/rallies.json; docs/results/rallies.md quotes it.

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
from sim_backend.wbc.player import WholeBodyPlayer  # noqa: E402

LOST_M = 0.15  # a receiver's paddle this far from its goal at the planned contact step: the arm was lost
OFF_M = 0.05  # a stroke whose paddle is this far off at the contact step met the ball badly


class _Players:
    """The whole-body players a run makes (their `contacts`: each stroke's paddle against its goal at the
    planned contact step)."""

    def __enter__(self) -> list[WholeBodyPlayer]:
        self.made: list[WholeBodyPlayer] = []
        self._init = WholeBodyPlayer.__init__
        made, init = self.made, self._init

        def recording_init(player, *args, **kwargs):
            init(player, *args, **kwargs)
            made.append(player)

        WholeBodyPlayer.__init__ = recording_init
        return self.made

    def __exit__(self, *exc) -> None:
        WholeBodyPlayer.__init__ = self._init


def rally_ends(events: list[dict], strokes: list[dict]) -> dict[str, int]:
    """Why each rally ended, from its last hit: the receiver's stroke for that ball (`strokes`: the players'
    contact records with the playing player's index as "player") more than LOST_M from its goal at its
    planned contact step ("receiver's arm lost") or less ("receiver near its goal"), no receiver's stroke
    reached its contact step and the hitter's own stroke played the clip's face because no aimed face landed
    ("no face lands"), or met the ball more than OFF_M off its goal ("hitter's paddle off") or within it
    ("hitter on its goal": the aim, the model or the rules), or was a floating paddle ("hitter not on the
    whole-body controller"), or struck the ball 50 ms or more from its planned contact; a void by its
    reason's first word."""
    ends: dict[str, int] = {}
    start = 0
    for i, e in enumerate(events):
        if e["kind"] not in ("point", "void"):
            continue
        point = events[start : i + 1]
        start = i + 1
        hits = [h for h in point if h["kind"] == "hit"]
        if e["kind"] == "void":
            why = "void: " + str(e.get("reason", "")).split(":")[0]
        elif not hits:
            why = "no hit"
        else:
            last = hits[-1]
            mine = [
                s
                for s in strokes
                if s["player"] == 1 - last["player"] and last["t"] < s["t_s"] <= e["t"] + 0.02
            ]
            own = [s for s in strokes if s["player"] == last["player"] and abs(s["t_s"] - last["t"]) < 0.05]
            if mine:
                why = "receiver's arm lost" if mine[0]["pos_error_m"] > LOST_M else "receiver near its goal"
            elif own and not math.isfinite(own[0]["aim_miss_m"]):
                why = "no face lands"
            elif own:
                why = "hitter's paddle off" if own[0]["pos_error_m"] > OFF_M else "hitter on its goal"
            elif all(s["player"] != last["player"] for s in strokes):
                why = "hitter not on the whole-body controller"
            else:
                why = "hit 50 ms or more from its planned contact"
        ends[why] = ends.get(why, 0) + 1
    return dict(sorted(ends.items()))


def strokes_by_steps(events: list[dict], strokes: list[dict]) -> dict[str, str]:
    """Of the strokes that struck the ball or whose ball ended the rally, how many were more than OFF_M off
    their goal at the contact step, by the steps planned for them ("off / all")."""
    ends = [e["t"] for e in events if e["kind"] in ("point", "void")]
    hits = [e["t"] for e in events if e["kind"] == "hit"]
    out: dict[int, list[int]] = {}
    for s in strokes:
        if not any(abs(h - s["t_s"]) < 0.05 for h in hits) and not any(0 <= t - s["t_s"] < 0.2 for t in ends):
            continue  # played after its point was over
        n = out.setdefault(int(s["steps"]), [0, 0])
        n[0] += s["pos_error_m"] > OFF_M
        n[1] += 1
    return {f"{k} steps": f"{v[0]} / {v[1]}" for k, v in sorted(out.items())}


def measure(players: tuple[PlayerSpec, PlayerSpec], points: int, seed: int, out: Path | None) -> dict:
    with _Players() as made:
        start = time.perf_counter()
        rec = simulate(MatchSettings(mode="rally", points=points, seed=seed, players=players))
        wall = time.perf_counter() - start
    strokes = [dict(c, player=p.side) for p in made for c in p.contacts]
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
        "rally_ends": rally_ends(rec.events, strokes),
        "strokes_off_by_steps": strokes_by_steps(rec.events, strokes),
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
