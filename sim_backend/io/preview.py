"""Preview pictures of a recording: a contact sheet of frames rendered with MuJoCo's offscreen renderer.

Headless machines render through EGL (sim_backend/__init__.py picks MUJOCO_GL=egl without a display). The
scene is the arena, the ball with a short trail of where it was, the paddles and, for humanoid
players, their bodies posed from the recorded joint angles.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from sim_backend.io.atomic import atomic_write
from sim_backend.io.recording import Recording
from sim_backend.world.arena import add_arena
from sim_backend.world.dimensions import BALL
from sim_backend.world.humanoid import ROOT_JOINT, PlayerConfig, add_humanoid
from sim_backend.world.paddle import add_paddle

TRAIL_S = 0.5


def _scene_model(rec: Recording) -> tuple[mujoco.MjModel, list[slice | None]]:
    """Arena, a mocap ball, each player (a humanoid posed from qpos, or a mocap paddle), and cameras.

    Returns the model and, per player, the qpos slice its recorded qpos goes to (None: floating).
    """
    spec = mujoco.MjSpec()
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080
    spec.visual.quality.shadowsize = 4096
    spec.add_texture(
        name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.32, 0.36, 0.42], rgb2=[0.05, 0.06, 0.08], width=512, height=512,
    )  # fmt: skip
    add_arena(spec, collide=False)
    spec.worldbody.add_light(pos=[0, 0, 4.0], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8], castshadow=True)
    spec.worldbody.add_light(
        pos=[0, -4, 3.0], dir=[0, 0.8, -0.6], diffuse=[0.45, 0.45, 0.45], castshadow=False
    )
    ball = spec.worldbody.add_body(name="ball", mocap=True)
    ball.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[BALL.radius_m * 1.4, 0, 0], rgba=[1, 0.55, 0.1, 1])
    kinds = [p["kind"] for p in rec.meta.get("players", [])] or ["floating"] * rec.n_players
    for k, kind in enumerate(kinds):
        if kind == "humanoid":
            info = rec.meta["players"][k]
            add_humanoid(spec, PlayerConfig(info["handedness"], info["height_m"]), f"p{k}_")
        else:
            body = spec.worldbody.add_body(name=f"paddle{k}", mocap=True)
            add_paddle(body, f"p{k}_", collide=False)
    spec.worldbody.add_camera(name="broadcast", pos=[0.0, -3.3, 1.85], xyaxes=[1, 0, 0, 0, 0.4, 0.92])
    model = spec.compile()
    slices: list[slice | None] = []
    for k, kind in enumerate(kinds):
        if kind == "humanoid":
            adr = model.jnt_qposadr[model.joint(f"p{k}_{ROOT_JOINT}").id]
            slices.append(slice(adr, adr + rec.qpos[k].shape[1]))
        else:
            slices.append(None)
    return model, slices


def render_frames(
    rec: Recording, frame_indices: list[int], width: int = 480, height: int = 270
) -> list[np.ndarray]:
    """RGB images (height, width, 3) of the given recording frames from the broadcast camera."""
    model, slices = _scene_model(rec)
    data = mujoco.MjData(model)
    images = []
    trail_frames = int(TRAIL_S * rec.rate_hz)
    with mujoco.Renderer(model, height, width) as renderer:
        for f in frame_indices:
            data.mocap_pos[0] = rec.ball_pos[f]
            mocap = 1
            for k, qslice in enumerate(slices):
                if qslice is None:
                    data.mocap_pos[mocap] = rec.paddle_pos[k, f]
                    data.mocap_quat[mocap] = rec.paddle_quat[k, f]
                    mocap += 1
                else:
                    data.qpos[qslice] = rec.qpos[k][f]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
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
    with atomic_write(path, suffix=".png") as tmp:
        Image.fromarray(sheet).save(tmp, format="PNG")
    return path
