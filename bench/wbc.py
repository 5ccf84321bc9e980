"""Whole-body controller benchmark: two humanoids on the whole-body QP against MuJoCo stepping the same
model, measured in the same loop; writes the "Whole-body controller" section of docs/benchmarks.md.

    .venv/bin/python bench/wbc.py              # 4 simulated seconds of cases 1-2, case 3 three times: ~3 min
    .venv/bin/python bench/wbc.py --seconds 1  # to check the script

Case 1 holds both bodies in the ready stance; case 2 plays a stroke clip in place on each (the
contact window's paddle task included); case 3 is what a user runs: `simulate --mode rally` with two
humanoids on the whole-body controller (seed 11), stroke planning, ball world and recording included,
run `--repeats` times (the same play; the median run counts and the range is shown: run it alone).
The body world steps at 240 Hz, one QP per body per step, as the match steps it (mj_step2, then mj_step1
at the new state, which the controllers read). The ratios against MuJoCo's own step of the model are the
figures (the machine is shared, so absolute rates are context), and where the time goes is measured by
function (wall clock).
"""

from __future__ import annotations

import argparse
import cProfile
import os
import platform
import pstats
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sections import write_section  # noqa: E402

from sim_backend.skill.motion_clip import load_clip  # noqa: E402
from sim_backend.wbc.body import BodyController, Command  # noqa: E402
from sim_backend.wbc.stance import FEASIBLE_MOTIONS  # noqa: E402
from sim_backend.wbc.track import ClipKinematics, ClipTrack  # noqa: E402
from sim_backend.world.body_world import build_body_world  # noqa: E402
from sim_backend.world.humanoid import PlayerConfig  # noqa: E402

CLIP = "backhand_drive_00"
GROUPS = {  # profile rows: label -> substrings of "file:function" (a function counts in its first match)
    "daqp solve (with its arrays, qp._qp)": ("qp.py:_qp",),
    "limb and table gap rows": (
        "qp.py:_self_contact_rows",
        "qp.py:_obstacle_rows",
        "self_contact.py",
        "mj_geomDistance",
    ),
    "other QP set-up (matrices, Jacobians, tasks)": ("qp.py", "tasks.py", "mj_jac", "mj_fullM"),
    "clip samples": ("track.py",),
}


def run(seconds: float, stroke: bool, profile: bool = False) -> dict:
    config = PlayerConfig()
    world = build_body_world([config, config], motors=[True, True])
    m = world.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    kin = ClipKinematics(config)
    clip = load_clip(FEASIBLE_MOTIONS / (f"{CLIP}.npz" if stroke else "ready.npz"))
    track = ClipTrack(clip, config, kin)
    bodies = [BodyController(m, p, forward=False) for p in world.players]
    yaws = [0.0, np.pi]
    q = [slice(p.root_qpos.start, p.joint_qpos.stop) for p in world.players]
    for i in range(2):  # each body in the clip's first frame on its own side
        d.qpos[q[i]] = track.sample(0.0, yaws[i]).qpos  # the yaw of side 1 turns the clip onto its side
    mujoco.mj_forward(m, d)  # the stages the controllers read, as BodyGroup.step leaves them
    t_contact = clip.contact_frame / clip.fps if clip.contact_frame >= 0 else -1.0
    steps = int(round(seconds / m.opt.timestep))
    control = raw = 0.0
    prof = cProfile.Profile() if profile else None
    for _ in range(steps):
        t = float(d.time)
        c0 = time.perf_counter()
        if prof:
            prof.enable()
        for i, body in enumerate(bodies):
            s = track.sample(t % max(track.duration_s, 1e-9) if stroke else 0.0, yaws[i])
            window = stroke and -0.3 <= (t % track.duration_s) - t_contact <= 0.05
            body.step(t, d, Command(s, paddle_weight=100.0 if window else 0.01))
        if prof:
            prof.disable()
        c1 = time.perf_counter()
        mujoco.mj_step2(m, d)
        mujoco.mj_step1(m, d)
        raw += time.perf_counter() - c1
        control += c1 - c0
    out = {
        "steps": steps,
        "raw_steps_per_s": steps / raw,
        "controlled_steps_per_s": steps / (raw + control),
        "ratio": raw / (raw + control),
        "x_real_time": seconds / (raw + control),
        "failures": sum(b.failures for b in bodies),
    }
    if prof:
        stats = pstats.Stats(prof)
        total = control
        shares = dict.fromkeys(GROUPS, 0.0)
        for f, v in stats.stats.items():
            name = f"{f[0]}:{f[2]}"
            label = next((g for g, keys in GROUPS.items() if any(k in name for k in keys)), None)
            if label is not None:
                shares[label] += v[2] / max(total, 1e-9)
        out["shares"] = shares
    return out


def rally(points: int) -> dict:
    """`simulate --mode rally` with two humanoids on the whole-body controller: wall clock by part."""
    from sim_backend.ballistics.planner import RacketPlanner
    from sim_backend.match.loop import simulate
    from sim_backend.players.humanoid import BodyGroup
    from sim_backend.settings import WBC_CONTROLLER, MatchSettings, PlayerSpec
    from sim_backend.wbc import qp as qp_module
    from sim_backend.wbc.player import WholeBodyPlayer
    from sim_backend.world.ball_world import BallWorld

    spent: dict[str, float] = {}
    unsolved = [0]
    parts = {  # label -> (owner, method); a part's time includes the parts it calls
        "controllers (QP set-up and solve, tasks)": (BodyController, "step"),
        "daqp solves (with their arrays)": (qp_module.InverseDynamicsQP, "_qp"),
        "stroke planning (choice, aim, steps)": (WholeBodyPlayer, "plan"),
        "players' set-up (stroke library)": (WholeBodyPlayer, "__init__"),
        "MuJoCo body world step (mj_step2 + mj_step1)": (BodyGroup, "step"),
        "ball world": (BallWorld, "advance"),
        "racket planner (serves, floating aim)": (RacketPlanner, "plan_return"),
    }
    originals = {}
    for label, (owner, name) in parts.items():
        f = getattr(owner, name)
        originals[label] = f

        def timed(*a, _f=f, _label=label, **k):
            c = time.perf_counter()
            try:
                out = _f(*a, **k)
            finally:
                spent[_label] = spent.get(_label, 0.0) + time.perf_counter() - c
            if _f is BodyController.step and out.status.startswith("no solution"):
                unsolved[0] += 1
            return out

        setattr(owner, name, timed)
    try:
        hp = PlayerSpec(kind="humanoid", controller=WBC_CONTROLLER)
        start = time.perf_counter()
        rec = simulate(MatchSettings(mode="rally", points=points, seed=11, players=(hp, hp)))
        wall = time.perf_counter() - start
    finally:
        for label, (owner, name) in parts.items():
            setattr(owner, name, originals[label])
    steps = rec.duration_s / 240.0**-1
    raw = spent["MuJoCo body world step (mj_step2 + mj_step1)"]
    return {
        "steps": int(round(steps)),
        "raw_steps_per_s": steps / raw,
        "controlled_steps_per_s": steps / wall,
        "ratio": raw / wall,
        "x_real_time": rec.duration_s / wall,
        "failures": unsolved[0],
        "shares": {label: v / wall for label, v in spent.items()},
        "wall_s": wall,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--points", type=int, default=3, help="rally points of case 3")
    ap.add_argument(
        "--repeats", type=int, default=3, help="runs of case 3 (the same play): the median counts"
    )
    args = ap.parse_args()
    # The same play again and again: the machine's own noise on it (measured: 1.58-1.77x on one play), the
    # median run's figures reported with the range.
    runs = sorted((rally(args.points) for _ in range(max(1, args.repeats))), key=lambda r: r["x_real_time"])
    match = runs[len(runs) // 2]
    spread = f"{runs[0]['x_real_time']:.2f}-{runs[-1]['x_real_time']:.2f}"
    rows = [
        ("ready stance, both bodies", run(args.seconds, False)),
        ("stroke clip in place, both bodies", run(args.seconds, True)),
        (
            f"humanoid rally, {args.points} points (`simulate --mode rally`, seed 11; median of {len(runs)} runs, "
            f"{spread}x)",
            match,
        ),
    ]
    prof = run(min(args.seconds, 2.0), True, profile=True)
    rev = os.popen(f"git -C {ROOT} rev-parse --short HEAD").read().strip()
    lines = [
        "## Whole-body controller (two humanoids, one QP per body per 240 Hz step)",
        "",
        f"Made by `.venv/bin/python bench/wbc.py` at commit {rev} on {platform.machine()}, "
        f"{os.cpu_count()} cores, mujoco {mujoco.__version__}, python {platform.python_version()}; one thread.",
        "",
        "| case | MuJoCo's own step of the model, steps/s | with both controllers, steps/s (ratio) | x real time | steps without a solution |",
        "|---|---|---|---|---|",
    ]
    for name, r in rows:
        lines.append(f"| {name} | {r['raw_steps_per_s']:.0f} | {r['controlled_steps_per_s']:.0f} ({r['ratio']:.3f}) | "
                     f"{r['x_real_time']:.2f} | {r['failures']} |")  # fmt: skip
    lines += ["", "Where the controllers' time goes (stroke case, profiled; shares of the controllers' time, "
              "profiler overhead included):", ""]  # fmt: skip
    lines += [f"- {label}: {100 * share:.0f} %" for label, share in prof["shares"].items()]
    lines += ["", f"Where the rally's wall clock goes (case 3, {match['wall_s']:.1f} s; a part includes the parts it "
              "calls: the daqp solves are inside the controllers, the controllers inside neither planning nor "
              "stepping):", ""]  # fmt: skip
    lines += [
        f"- {label}: {100 * share:.0f} %"
        for label, share in sorted(match["shares"].items(), key=lambda kv: -kv[1])
    ]
    lines += [
        "",
        "In the rally, steps without a solution are the QP steps that fell back to the safe hold (a fallen body is limp and solves nothing).",
    ]
    print("\n".join(lines))
    write_section("wbc", lines)


if __name__ == "__main__":
    main()
