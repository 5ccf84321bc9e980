"""The add-on's half of the demo, run under the bpy wheel: install the built extension as a user
would, simulate a short match through its operators, bake it, render a frame and a short clip, save the .blend.

    .venv-bpy311/bin/python tools/blender_demo.py out/blender
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from blender_session import install_extension  # noqa: E402


def main(out: Path) -> int:
    out = out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    bpy = install_extension()
    scene = bpy.context.scene
    scene.render.fps = 30
    s = scene.tabletennis
    s.player_0.kind = "humanoid"  # plays strokes with the shipped tracking controller
    s.first_server = 1
    s.points = 3
    s.seed = 0
    s.recording_path = str(out / "match.npz")
    bpy.ops.tabletennis.create_arena()
    start = time.perf_counter()
    bpy.ops.tabletennis.simulate()  # synchronous under the bpy wheel, then bakes
    print(f"blender: simulated and baked in {time.perf_counter() - start:.1f} s: {s.status}")
    s.camera_rig = "SIDE"
    bpy.ops.tabletennis.add_camera()
    scene.render.resolution_x, scene.render.resolution_y = 640, 360
    s.render_engine = "BLENDER_WORKBENCH"
    s.render_path = str(out) + os.sep
    hits = sorted(m.frame for m in scene.timeline_markers if m.name.startswith("hit"))
    first_hit = hits[0] if hits else scene.frame_start
    scene.frame_set(first_hit + 3)
    bpy.ops.tabletennis.render()  # a still of the first return
    print(f"blender: {s.status}")
    # A short clip (2 s around the first hit) as a video, then the full range back for the .blend.
    full = scene.frame_start, scene.frame_end
    scene.frame_start, scene.frame_end = max(full[0], first_hit - 30), min(full[1], first_hit + 30)
    scene.render.resolution_x, scene.render.resolution_y = 480, 270
    s.camera_rig = "RALLY"  # the clip from the broadcast view that follows the rally
    bpy.ops.tabletennis.add_camera()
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
    sys.exit(main(Path(sys.argv[1] if len(sys.argv) > 1 else "out/blender")))
