"""Training curves as PNG: `python -m training.plots RUN_DIR [RUN_DIR ...] --out docs/results/curves.png`.

Reads each run's metrics.jsonl and plots every numeric metric it logs against samples, one panel
per metric (the run directories' names label the lines).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sim_backend.io.atomic import atomic_write  # noqa: E402

SKIP = {"update", "samples", "balls", "wall_s", "episodes"}


def load_metrics(run_dir: Path) -> list[dict]:
    path = run_dir / "metrics.jsonl"
    if not path.is_file():
        raise SystemExit(f"error: {path} does not exist")
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def plot_runs(run_dirs: list[Path], out: Path, metrics: list[str] | None = None) -> Path:
    runs = {d.name: load_metrics(d) for d in run_dirs}
    names = metrics or sorted(
        {
            k
            for rows in runs.values()
            for r in rows
            for k, v in r.items()
            if k not in SKIP and isinstance(v, int | float)
        }
    )
    cols = min(3, len(names))
    rows = (len(names) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.5 * cols, 3.0 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        for label, data in runs.items():
            # Imitation runs count samples; the ball-control learner counts balls (one decision each).
            xs = [r.get("samples", r.get("balls")) for r in data if isinstance(r.get(name), int | float)]
            ys = [r[name] for r in data if isinstance(r.get(name), int | float)]
            ax.plot(xs, ys, label=label, linewidth=1.2)
        ax.set_title(name.replace("_", " "), fontsize=10)
        ax.set_xlabel("samples" if "samples" in next(iter(runs.values()))[0] else "balls", fontsize=8)
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(names) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    return save_png(fig, out)


def save_png(fig, out: Path) -> Path:
    """Lay out `fig`, write it to `out` atomically, and close it."""
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(out, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m training.plots")
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=Path("docs/results/training_curves.png"))
    parser.add_argument("--metrics", nargs="*")
    args = parser.parse_args()
    print(plot_runs(args.runs, args.out, args.metrics))


if __name__ == "__main__":
    main()
