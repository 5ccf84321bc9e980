"""Benchmarks of the simulation core; writes docs/benchmarks.md.

    .venv/bin/python bench/run.py            # all, about 5 minutes on 2 cores
    .venv/bin/python bench/run.py --quick    # smaller counts, to check the script

Speed is reported as ratios measured in the same run (ours / MuJoCo's own stepping of the same
model), and as multiples of real time; the machine is shared and noisy, so absolute numbers are
context, the ratios are the figures.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sections import kept_sections  # noqa: E402

from sim_backend.io.summary import summarize  # noqa: E402
from sim_backend.match.loop import simulate  # noqa: E402
from sim_backend.settings import MatchSettings, PlayerSpec  # noqa: E402
from sim_backend.world.ball_world import BallWorld  # noqa: E402
from sim_backend.world.humanoid import PlayerConfig, ready_pose  # noqa: E402
from training.envs import DrillEnv  # noqa: E402
from training.envs.body_batch import BodyBatch  # noqa: E402


def best_of(fn, repeats: int = 3) -> float:
    """Fastest wall-clock of `repeats` runs of fn (the least disturbed by other processes)."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def body_stepping(n_envs: int, nthread: int, control_steps: int) -> dict:
    """Body steps per second: raw mujoco.batch (zero controls) vs our BodyBatch and the full DrillEnv."""
    env = DrillEnv(n_envs, nthread=nthread)
    model = env.sim.bodies.model
    substeps = env.sim.body_steps
    raw = mujoco.batch.Batch(model, n_envs, nthread=nthread)
    raw.reset(keyframe=env.sim.bodies.key)
    t_raw = best_of(lambda: [raw.step(nstep=substeps) for _ in range(control_steps)])

    bodies = BodyBatch(env.sim.bodies.world, n_envs, nthread=nthread)
    bodies.reset_ready(np.arange(n_envs))
    targets = np.tile(ready_pose(PlayerConfig()), (n_envs, 1))
    ids = bodies.world.players[0].actuator_ids

    def ours_bodies() -> None:
        for _ in range(control_steps):
            bodies.ctrl[:, ids] = targets
            for _ in range(substeps):
                bodies.step()
                bodies.paddles()

    t_bodies = best_of(ours_bodies)
    t_env = best_of(lambda: [env.step(targets) for _ in range(control_steps)])
    steps = n_envs * control_steps * substeps
    return {
        "raw": steps / t_raw,
        "bodies": steps / t_bodies,
        "env": steps / t_env,
        "env_control_steps": n_envs * control_steps / t_env,
    }


def ball_substeps(n_envs: int, blocks: int) -> float:
    world = BallWorld(n_envs, nthread=1)
    world.set_ball(np.arange(n_envs), (0.0, 0.0, 3.0), (1.0, 0.0, 0.0))
    t = best_of(lambda: [world.advance(10) for _ in range(blocks)], repeats=2)
    return n_envs * blocks * 10 / t


def match_realtime(players: tuple[PlayerSpec, PlayerSpec], points: int) -> tuple[float, float]:
    settings = MatchSettings(mode="match", points=points, seed=1, players=players)
    t = time.perf_counter()
    rec = simulate(settings)
    wall = time.perf_counter() - t
    return rec.duration_s / wall, rec.duration_s


def rally_quality(rallies: int, seed: int) -> dict:
    t = time.perf_counter()
    rec = simulate(MatchSettings(mode="rally", points=rallies, seed=seed))
    wall = time.perf_counter() - t
    s = summarize(rec)
    return {"summary": s, "wall_s": wall, "sim_s": rec.duration_s}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", default=str(ROOT / "docs" / "benchmarks.md"))
    args = parser.parse_args()
    q = args.quick
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout
    lines = [
        "# Benchmarks",
        "",
        f"Made by `.venv/bin/python bench/run.py{' --quick' if q else ''}` at commit {commit.strip() or '?'} on "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, mujoco {mujoco.__version__}, "
        f"python {platform.python_version()}. Ratios are measured in the same run; the best of 3 runs counts.",
        "",
        "## Batched body stepping (one humanoid per env, 240 Hz, ready-pose PD targets)",
        "",
        "| envs | threads | raw MuJoCo batch steps/s | BodyBatch steps/s (ratio) | DrillEnv body steps/s (ratio) "
        "| DrillEnv control steps/s (30 Hz) |",
        "|---|---|---|---|---|---|",
    ]
    for n, threads in ((64, 1), (64, 2), (256, 2)):
        r = body_stepping(n, threads, 10 if q else 40)
        lines.append(
            f"| {n} | {threads} | {r['raw']:.0f} | {r['bodies']:.0f} ({r['bodies'] / r['raw']:.2f}) "
            f"| {r['env']:.0f} ({r['env'] / r['raw']:.2f}) | {r['env_control_steps']:.0f} |"
        )
        print(lines[-1], flush=True)
    lines += [
        "",
        "BodyBatch is our wrapper (PD targets in, paddle states out every body step); DrillEnv adds the ball",
        "world (5 substeps at 1200 Hz per body step), contact handling, rewards, observations and resets.",
        "",
        "## Ball world",
        "",
        f"Ball substeps per second, one thread, 64 envs: {ball_substeps(64, 50 if q else 300):.0f}.",
        "",
        "## Matches against real time (one core, one match)",
        "",
        "| players | simulated s | x real time |",
        "|---|---|---|",
    ]
    for label, players in (
        ("floating, floating", (PlayerSpec(), PlayerSpec())),
        ("humanoid, humanoid (ready pose under PD)", (PlayerSpec("humanoid"), PlayerSpec("humanoid"))),
    ):
        factor, sim_s = match_realtime(players, 2 if q else 8)
        lines.append(f"| {label} | {sim_s:.1f} | {factor:.1f} |")
        print(lines[-1], flush=True)
    n_rallies = 20 if q else 210  # voided rallies count a quarter, so 210 asked leave >= 200 decided
    r = rally_quality(n_rallies, seed=0)
    s = r["summary"]
    land = s["landing_error_m"]
    lines += [
        "",
        "## Floating-paddle rallies (cooperative rally mode, default imprecision)",
        "",
        f"`python -m sim_backend simulate --mode rally --points {n_rallies} --seed 0 --out rally.npz` then "
        "`python -m sim_backend info rally.npz`:",
        "",
        f"- rallies: {s['points']} decided, {s['voids']} voided, {s['lets']} lets",
        f"- hits per rally: mean {s['mean_rally_length']:.1f}",
        f"- landing error vs target: mean {land['mean']:.3f} m, median {land['median']:.3f} m over {land['count']} "
        f"landed; {land['missed']} returns missed the far half",
        f"- faults: {', '.join(f'{k} {v}' for k, v in sorted(s['faults_by_reason'].items()))}",
        f"- {r['sim_s']:.0f} s of play simulated in {r['wall_s']:.0f} s",
    ]
    print("\n".join(lines[-6:]), flush=True)
    out = Path(args.out)
    # Keep the sections the other benchmarks write (bench/bake.py needs Blender, bench/skills.py the
    # controllers; each is run on its own).
    blocks = kept_sections(out)
    out.write_text("\n".join(lines) + "\n" + "".join(f"\n{b}\n" for b in blocks))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
