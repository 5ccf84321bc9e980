"""Plot one directed forehand drive six ways (its own, slow, a 0.4 m arc, top-, back- and sidespin): side view
and from above, from the recordings (floating players, exact strokes) -> docs/results/shot_directions.png.

    .venv/bin/python tools/shot_directions.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim_backend.match.loop import simulate  # noqa: E402
from sim_backend.settings import MatchSettings, PlayerSpec, Shot  # noqa: E402
from sim_backend.world.dimensions import NET, TABLE  # noqa: E402

TARGET = (1.0, 0.2)
CASES = (
    ("own", {}),
    ("speed slow", {"speed": "slow"}),
    ("arc 0.4 m", {"arc_m": 0.4}),
    ("topspin", {"spin": "top"}),
    ("backspin", {"spin": "back"}),
    ("sidespin", {"spin": "side"}),
)


def main() -> None:
    exact = PlayerSpec(normal_noise_rad=0.0, speed_noise=0.0)
    fig, (side, top) = plt.subplots(2, 1, figsize=(9, 7))
    for name, directions in CASES:
        shot = Shot("forehand_drive", TARGET, 0, **directions)
        settings = MatchSettings(
            mode="rally", points=1, seed=3, shots=(shot,), players=(exact, exact), first_server=1
        )
        rec = simulate(settings)
        k, hit = next((i, e) for i, e in enumerate(rec.events) if e["kind"] == "hit" and e.get("target"))
        bounce = next(e for e in rec.events[k + 1 :] if e["kind"] == "bounce")
        flight = rec.ball_pos[(rec.time >= hit["t"]) & (rec.time <= bounce["t"])]
        w = rec.ball_spin[int(np.searchsorted(rec.time, hit["t"])) + 2]
        label = f"{name}: {bounce['t'] - hit['t']:.2f} s, spin ({w[0]:.0f}, {w[1]:.0f}, {w[2]:.0f}) rad/s"
        side.plot(flight[:, 0], flight[:, 2], label=label)
        top.plot(flight[:, 0], flight[:, 1], label=name)
    z = TABLE.surface_z_m
    side.plot([-TABLE.half_length_m, TABLE.half_length_m], [z, z], color="tab:blue", lw=3, alpha=0.4)
    side.plot([0, 0], [z, z + NET.height_m], color="k", lw=3)
    side.plot(TARGET[0], z, "kx", ms=10)
    top.plot(*TARGET, "kx", ms=10)
    top.axvline(0.0, color="k", lw=0.8)
    side.set_ylabel("height z (m)")
    side.set_title(f"one directed forehand drive to {TARGET}, six ways: side view (net at x = 0, target x)")
    side.legend(fontsize=7, loc="upper left")
    side.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("along the table x (m)")
    top.set_ylabel("across y (m)")
    top.set_title("seen from above")
    fig.tight_layout()
    out = ROOT / "docs" / "results" / "shot_directions.png"
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
