"""Contact sheets of humanoid strokes in a recording: one row per paddle contact, frames around it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim_backend.io.atomic import atomic_write
from sim_backend.io.preview import render_frames
from sim_backend.io.recording import Recording

OFFSETS_S = (-0.45, -0.25, -0.1, 0.0, 0.15)


def stroke_sheet(
    rec: Recording, path: str | Path, max_rows: int = 6, width: int = 360, height: int = 220
) -> Path:
    """A PNG: for up to `max_rows` humanoid hits, the broadcast view at OFFSETS_S around the contact."""
    from PIL import Image, ImageDraw

    kinds = [p["kind"] for p in rec.meta["players"]]
    hits = [e for e in rec.events if e["kind"] == "hit" and kinds[e.get("player", 0)] == "humanoid"][
        :max_rows
    ]
    if not hits:
        raise ValueError("the recording has no paddle contact by a humanoid")
    label_h = 18
    sheet = Image.new("RGB", (width * len(OFFSETS_S), (height + label_h) * len(hits)), "white")
    draw = ImageDraw.Draw(sheet)
    for r, e in enumerate(hits):
        frames = [
            int(np.clip(np.searchsorted(rec.time, e["t"] + dt), 0, rec.n_frames - 1)) for dt in OFFSETS_S
        ]
        images = render_frames(rec, frames, width, height)
        y = r * (height + label_h)
        before = [
            x
            for x in rec.events
            if x["t"] <= e["t"] and x is not e and x["kind"] in ("serve", "hit", "bounce")
        ]
        skill = e.get("skill") or ("serve" if before and before[-1]["kind"] == "serve" else "?")
        draw.text((4, y + 3), f"hit {r + 1}: player {e.get('player')} ({skill}) at t = {e['t']:.2f} s; frames at "
                  + ", ".join(f"{dt:+.2f}" for dt in OFFSETS_S) + " s", fill="black")  # fmt: skip
        for c, img in enumerate(images):
            sheet.paste(Image.fromarray(img), (c * width, y + label_h))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path, suffix=".png") as tmp:
        sheet.save(tmp, format="PNG")
    return path
