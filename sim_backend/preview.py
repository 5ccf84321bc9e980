"""Preview pictures of a recording: a contact sheet of frames rendered with MuJoCo's offscreen renderer.

Headless machines render through EGL (sim_backend/__init__.py picks MUJOCO_GL=egl without a display). The
scene is the arena, the ball with a short trail of where it was, the paddles and, for humanoid
players, their bodies posed from the recorded joint angles.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import mujoco
import numpy as np

from sim_backend.arena import add_arena
from sim_backend.dimensions import BALL
from sim_backend.paddle import add_paddle
from sim_backend.recording import Recording

TRAIL_S = 0.5


def _scene_model(rec: Recording) -> tuple[mujoco.MjModel, list[int]]:
    """Arena, a mocap ball, a mocap paddle per player, and a free camera looking down the side line."""
    spec = mujoco.MjSpec()
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080
    spec.visual.quality.shadowsize = 2048
    add_arena(spec, collide=False)
    spec.worldbody.add_light(pos=[0, 0, 4.0], dir=[0, 0, -1], diffuse=[0.9, 0.9, 0.9], castshadow=True)
    spec.worldbody.add_light(pos=[0, -4, 3.0], dir=[0, 0.8, -0.6], diffuse=[0.4, 0.4, 0.4])
    ball = spec.worldbody.add_body(name="ball", mocap=True)
    ball.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[BALL.radius_m * 1.5, 0, 0], rgba=[1, 0.55, 0.1, 1])
    mocaps = []
    for k in range(rec.n_players):
        body = spec.worldbody.add_body(name=f"paddle{k}", mocap=True)
        add_paddle(body, f"p{k}_", collide=False)
        mocaps.append(k)
    spec.worldbody.add_camera(name="broadcast", pos=[0.0, -4.2, 2.4], xyaxes=[1, 0, 0, 0, 0.5, 0.87])
    return spec.compile(), mocaps


def render_frames(
    rec: Recording, frame_indices: list[int], width: int = 480, height: int = 270
) -> list[np.ndarray]:
    """RGB images (height, width, 3) of the given recording frames from the broadcast camera."""
    model, _ = _scene_model(rec)
    data = mujoco.MjData(model)
    images = []
    trail_frames = int(TRAIL_S * rec.rate_hz)
    with mujoco.Renderer(model, height, width) as renderer:
        for f in frame_indices:
            data.mocap_pos[0] = rec.ball_pos[f]
            for k in range(rec.n_players):
                data.mocap_pos[1 + k] = rec.paddle_pos[k, f]
                data.mocap_quat[1 + k] = rec.paddle_quat[k, f]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera="broadcast")
            scene = renderer.scene
            for g in range(max(0, f - trail_frames), f, 3):
                if scene.ngeom >= scene.maxgeom:
                    break
                fade = (g - (f - trail_frames)) / max(trail_frames, 1)
                mujoco.mjv_initGeom(
                    scene.geoms[scene.ngeom],
                    mujoco.mjtGeom.mjGEOM_SPHERE,
                    np.array([BALL.radius_m * 0.6, 0, 0]),
                    rec.ball_pos[g],
                    np.eye(3).ravel(),
                    np.array([1.0, 0.8, 0.3, 0.25 + 0.5 * fade], dtype=np.float32),
                )
                scene.ngeom += 1
            images.append(renderer.render().copy())
    return images


def contact_sheet_frames(rec: Recording, n: int = 6) -> list[int]:
    """Frames to show: the moments of the first hits (or evenly spread frames if there are few)."""
    hits = [e["t"] for e in rec.events if e["kind"] == "hit"]
    times = hits[:n] if len(hits) >= n else list(np.linspace(rec.time[0], rec.time[-1], n))
    return [int(np.clip(np.searchsorted(rec.time, t), 0, rec.n_frames - 1)) for t in times]


def write_contact_sheet(rec: Recording, path: str | Path, n: int = 6, columns: int = 3) -> Path:
    """Render `n` frames of the recording into one PNG grid, written atomically."""
    from PIL import Image

    images = render_frames(rec, contact_sheet_frames(rec, n))
    h, w, _ = images[0].shape
    rows = (len(images) + columns - 1) // columns
    sheet = np.full((rows * h, columns * w, 3), 255, dtype=np.uint8)
    for i, img in enumerate(images):
        r, c = divmod(i, columns)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = img
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".png")
    os.close(fd)
    try:
        Image.fromarray(sheet).save(tmp, format="PNG")
        os.chmod(tmp, 0o644)  # mkstemp makes it private; a picture is for sharing
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
