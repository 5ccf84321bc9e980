"""Ball-flight prediction for the planners: `flight.landing` against the same midpoint steps taken one
`flight.step` call at a time (what `landing` did before it was written out on scalars), on the same
struck balls in the same run; writes the "Flight prediction" section of docs/benchmarks.md.

    .venv/bin/python bench/flight.py             # 20 000 balls, each landed 4 ways, about 25 s
    .venv/bin/python bench/flight.py --n 2000    # to check the script

Why it matters: the whole-body player's face search predicts some 500 landings per stroke it plans, and
in humanoid rallies those were a fifth of the wall-clock (profiled, docs/wbc.md "Speed").
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sections import write_section  # noqa: E402

from sim_backend.ballistics.flight import CONTACT_Z_M, Aero, BallState, landing, step  # noqa: E402
from sim_backend.world.dimensions import BALL, NET, TABLE  # noqa: E402
from sim_backend.world.physics import BallPhysics  # noqa: E402


def stepped(start: BallState, aero: Aero) -> tuple[BallState | None, float]:
    """The reference: `step` after `step`, the crossings interpolated as `landing` does."""
    p, v, w, t, clearance, dt = start.pos, start.vel, start.spin, start.t_s, -math.inf, 0.008
    for _ in range(500):
        p2, v2, w2 = step(aero, p, v, w, dt)
        if p[0] * p2[0] <= 0.0 and p[0] != p2[0]:
            f = p[0] / (p[0] - p2[0])
            clearance = p[2] + f * (p2[2] - p[2]) - BALL.radius_m - (TABLE.surface_z_m + NET.height_m)
        if p2[2] < CONTACT_Z_M <= p[2] and v2[2] < 0:
            f = (p[2] - CONTACT_Z_M) / (p[2] - p2[2])
            pos = (p[0] + f * (p2[0] - p[0]), p[1] + f * (p2[1] - p[1]), CONTACT_Z_M)
            return BallState(t + f * dt, pos, v2, w2), clearance
        p, v, w, t = p2, v2, w2, t + dt
    return None, clearance


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=20000)
    args = ap.parse_args()
    aero = Aero.from_physics(BallPhysics())
    rng = np.random.default_rng(0)
    # Balls just struck from the near end: 1-25 m/s forward, topspin to backspin.
    balls = [
        BallState(0.0, tuple(rng.uniform((-1.6, -0.8, 0.8), (-0.5, 0.8, 1.3))),
                  tuple(rng.uniform((1, -3, -4), (25, 3, 5))), tuple(rng.uniform((-400, -400, -200), (400, 400, 200))))
        for _ in range(args.n)
    ]  # fmt: skip
    # As numpy scalars (how the planners pass them: states carried from numpy arrays) and as floats.
    as_floats = [BallState(0.0, *(tuple(map(float, x)) for x in (b.pos, b.vel, b.spin))) for b in balls]
    times, outs = {}, {}
    for kind, given in (("numpy", balls), ("float", as_floats)):
        for name, fn in (("step", stepped), ("landing", lambda b, a: landing(b, aero=a))):
            start = time.perf_counter()
            outs[kind, name] = [fn(b, aero) for b in given]
            times[kind, name] = (time.perf_counter() - start) / args.n
    worst = max(
        math.dist(a[0].pos, b[0].pos)
        for k in ("numpy", "float")
        for a, b in zip(outs[k, "landing"], outs[k, "step"], strict=True)
        if a[0] is not None and b[0] is not None
    )
    rev = os.popen(f"git -C {ROOT} rev-parse --short HEAD").read().strip()
    lines = [
        "## Flight prediction (a struck ball to its landing, one core)",
        "",
        f"Made by `.venv/bin/python bench/flight.py` at commit {rev} on {platform.machine()}, "
        f"python {platform.python_version()}; {args.n} balls struck 1-25 m/s with up to 400 rad/s of spin.",
        "",
        "| balls given as | `flight.step` after `flight.step` (the reference), µs per landing | `flight.landing`, µs (ratio) |",
        "|---|---|---|",
        *(
            f"| {label} | {1e6 * times[k, 'step']:.0f} | {1e6 * times[k, 'landing']:.0f} "
            f"({times[k, 'landing'] / times[k, 'step']:.2f}) |"
            for k, label in (
                ("numpy", "numpy scalars (as the planners pass them)"),
                ("float", "Python floats"),
            )
        ),
        "",
        f"Largest difference between the two landings: {worst:.1e} m (the same arithmetic).",
    ]
    print("\n".join(lines))
    write_section("flight", lines)


if __name__ == "__main__":
    main()
