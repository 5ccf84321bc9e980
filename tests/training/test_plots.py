"""Training curves: one panel per metric, every run a line."""

from __future__ import annotations

import json

from PIL import Image

from training.plots import plot_runs


def test_plot_runs_writes_a_png(tmp_path):
    for name, slope in (("run_a", 1.0), ("run_b", 2.0)):
        d = tmp_path / name
        d.mkdir()
        rows = [
            {"update": i, "samples": 1000 * i, "reward": slope * i, "loss": 1.0 / i} for i in range(1, 20)
        ]
        (d / "metrics.jsonl").write_text("\n".join(json.dumps(r) for r in rows))
    out = plot_runs([tmp_path / "run_a", tmp_path / "run_b"], tmp_path / "curves.png")
    with Image.open(out) as img:
        w, h = img.size
        assert img.format == "PNG"
        # Two metrics side by side: 2 x 4.5 in wide, 3 in high, at 110 dpi.
        assert (w, h) == (990, 330)
