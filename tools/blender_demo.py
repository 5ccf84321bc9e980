"""The add-on's half of the demo, run under the bpy wheel: install the built extension as a user
would, simulate a short match through its operators, bake it, render a still of each point and a short clip
from the default camera (the broadcast side view, framed per point), save the .blend.

    .venv-bpy311/bin/python tools/blender_demo.py out/blender [--docs docs/results]

With --docs the stills are also copied there as cinematic_point<N>.png (the README's pictures).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from blender_session import install_extension  # noqa: E402


def main(out: Path, docs: Path | None = None) -> int:
    out = out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    bpy = install_extension()
    scene = bpy.context.scene
    scene.render.fps = 30
    scene.render.resolution_x, scene.render.resolution_y = 480, 270  # the cameras frame for this aspect
    s = scene.tabletennis
    s.player_0.kind = "humanoid"  # plays strokes with the shipped tracking controller
    s.first_server = 1
    s.points = 3
    s.seed = 0
    s.recording_path = str(out / "match.npz")
    bpy.ops.tabletennis.create_arena()  # floor, table, net, a sun, a lit world and the default camera
    start = time.perf_counter()
    bpy.ops.tabletennis.simulate()  # synchronous under the bpy wheel, then bakes
    print(f"blender: simulated and baked in {time.perf_counter() - start:.1f} s: {s.status}")
    s.render_engine = "BLENDER_WORKBENCH"
    s.render_path = str(out) + os.sep
    scene.render.image_settings.compression = 100  # small PNGs
    cuts = sorted(m.frame for m in scene.timeline_markers if m.name.startswith("cut point"))
    hits = sorted(m.frame for m in scene.timeline_markers if m.name.startswith("hit"))
    stills = []
    for k, first in enumerate(cuts or [scene.frame_start]):  # a still of each point: just after its first hit
        after = [h for h in hits if h >= first and (k + 1 >= len(cuts) or h < cuts[k + 1])]
        scene.frame_set((after[0] if after else first) + 3)
        bpy.ops.tabletennis.render()
        stills.append(Path(scene.render.filepath))
        print(f"blender: {s.status} ({scene.camera.name})")
    if docs is not None:
        docs.mkdir(parents=True, exist_ok=True)
        for k, still in enumerate(stills, start=1):
            shutil.copyfile(still, docs / f"cinematic_point{k}.png")
        print(f"blender: copied {len(stills)} stills to {docs}")
    first_hit = hits[0] if hits else scene.frame_start
    # A short clip (2 s around the first hit) as a video, then the full range back for the .blend.
    full = scene.frame_start, scene.frame_end
    scene.frame_start, scene.frame_end = max(full[0], first_hit - 30), min(full[1], first_hit + 30)
    s.render_format = "FFMPEG"
    start = time.perf_counter()
    bpy.ops.tabletennis.render(animation=True)
    clips = sorted(out.glob("match_*.mp4"))
    print(
        f"blender: rendered {clips[-1].name if clips else 'no clip'} in {time.perf_counter() - start:.1f} s"
    )
    scene.frame_start, scene.frame_end = full
    bpy.ops.wm.save_as_mainfile(filepath=str(out / "match.blend"), compress=True)
    print(f"blender: saved {out / 'match.blend'} (frames {scene.frame_start}-{scene.frame_end} at 30 fps)")
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="out/blender", type=Path)
    parser.add_argument("--docs", type=Path, help="also copy the stills here as cinematic_point<N>.png")
    args = parser.parse_args()
    sys.exit(main(args.out, args.docs))
