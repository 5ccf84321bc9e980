"""A contact sheet of stroke clips played in place by the whole-body controller (docs/results/wbc_strokes.png):
one row per clip, frames from 0.3 s before to 0.3 s after the contact, seen from the side.

    .venv/bin/python tools/wbc_sheet.py
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image, ImageDraw  # noqa: E402

import sim_backend  # noqa: E402, F401  (chooses EGL for offscreen rendering before MuJoCo is imported)
from sim_backend.skill.motion_clip import load_clip  # noqa: E402
from sim_backend.wbc.body import BodyController, Command  # noqa: E402
from sim_backend.wbc.tasks import TaskWeights  # noqa: E402
from sim_backend.wbc.track import ClipTrack  # noqa: E402
from sim_backend.world.body_world import build_body_world  # noqa: E402
from sim_backend.world.humanoid import PlayerConfig  # noqa: E402

CLIPS = (
    ("backhand_drive_00", 0.0),
    ("forehand_drive_00", 0.0),
    ("forehand_push_00", -0.1),
    ("forehand_drive_02", 0.0),
)
OFFSETS_S = (-0.3, -0.1, 0.0, 0.1, 0.3)
W, H = 320, 240


def frames(name: str, shift_x: float) -> list[np.ndarray]:
    config = PlayerConfig()
    world = build_body_world([config], motors=[True])
    m, p = world.model, world.players[0]
    d = mujoco.MjData(m)
    clip = load_clip(ROOT / "presets" / "motions" / f"{name}.npz")
    track = ClipTrack(clip, config)
    shift = np.array([shift_x, 0.0, 0.0])
    d.qpos[p.root_qpos.start : p.joint_qpos.stop] = track.qpos[0]
    d.qpos[p.root_qpos.start] += shift_x
    d.qvel[p.root_qvel.start : p.joint_qvel.stop] = track.qvel[0]
    body, w = BodyController(m, p), TaskWeights()
    t_contact = clip.contact_frame / clip.fps
    wanted = [t_contact + o for o in OFFSETS_S]
    cam = mujoco.MjvCamera()
    cam.lookat[:] = [-1.4, 0.0, 0.8]
    cam.distance, cam.azimuth, cam.elevation = 3.2, 60.0, -12.0
    out = []
    with mujoco.Renderer(m, H, W) as renderer:
        while wanted:
            t = float(d.time)
            if t >= wanted[0] - 0.5 * m.opt.timestep:
                mujoco.mj_forward(m, d)
                renderer.update_scene(d, cam)
                out.append(renderer.render())
                wanted.pop(0)
            dt_c = t - t_contact
            weight = w.paddle_contact if -w.contact_before_s <= dt_c <= w.contact_after_s else w.paddle_free
            body.step(t, d, Command(track.sample(t, 0.0, shift), paddle_weight=weight))
            mujoco.mj_step(m, d)
    return out


def main() -> None:
    sheet = Image.new("RGB", (W * len(OFFSETS_S), (H + 18) * len(CLIPS)), "white")
    draw = ImageDraw.Draw(sheet)
    for row, (name, shift_x) in enumerate(CLIPS):
        y = row * (H + 18)
        draw.text(
            (4, y + 2),
            f"{name}" + (f" (played {-shift_x:.2f} m further back)" if shift_x else ""),
            fill="black",
        )
        for col, img in enumerate(frames(name, shift_x)):
            sheet.paste(Image.fromarray(img), (col * W, y + 18))
            draw.text((col * W + 4, y + 20), f"{OFFSETS_S[col]:+.1f} s", fill="white")
    out = ROOT / "docs" / "results" / "wbc_strokes.png"
    sheet.save(out)
    print(out)


if __name__ == "__main__":
    main()
