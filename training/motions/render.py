"""Pictures of a clip for people to judge: a contact-sheet PNG and a short animated GIF (MuJoCo offscreen)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

import sim_backend  # noqa: F401  (chooses MUJOCO_GL=egl on a headless machine before mujoco renders)
from sim_backend.io.atomic import atomic_write
from sim_backend.skill.motion_clip import MotionClip
from sim_backend.world.arena import add_arena
from sim_backend.world.humanoid import ROOT_JOINT, add_humanoid

# Three views of player 0 (pelvis near x = -1.82 m, facing +x): from its forehand side, from the
# front across the table, and from behind.
CAMERAS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "side": ((-1.65, -3.1, 1.15), (-1.65, 0.0, 0.95)),
    "front": ((-0.35, -1.05, 2.0), (-1.85, -0.05, 1.0)),
    "back": ((-4.0, -1.4, 1.8), (-1.6, 0.0, 1.0)),
}
TRAIL_RGBA = (1.0, 0.85, 0.1, 0.8)
CONTACT_RGBA = (1.0, 0.2, 0.2, 1.0)


def _scene(clip: MotionClip) -> tuple[mujoco.MjModel, slice]:
    spec = mujoco.MjSpec()
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    spec.visual.quality.shadowsize = 2048
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    add_arena(spec, collide=False)
    spec.worldbody.add_light(
        pos=[-1.5, -1.0, 4.0], dir=[0, 0.2, -1], diffuse=[0.7, 0.7, 0.7], castshadow=True
    )
    add_humanoid(spec, clip.config, "p0_")
    for name, (pos, target) in CAMERAS.items():
        fwd = np.subtract(target, pos)
        fwd /= np.linalg.norm(fwd)
        right = np.cross(fwd, [0, 0, 1])
        right /= np.linalg.norm(right)
        up = np.cross(right, fwd)
        spec.worldbody.add_camera(name=name, pos=list(pos), xyaxes=[*right, *up])
    model = spec.compile()
    adr = int(model.jnt_qposadr[model.joint(f"p0_{ROOT_JOINT}").id])
    return model, slice(adr, adr + clip.qpos.shape[1])


def _add_sphere(scene: mujoco.MjvScene, pos: np.ndarray, radius: float, rgba: Sequence[float]) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    mujoco.mjv_initGeom(
        scene.geoms[scene.ngeom],
        mujoco.mjtGeom.mjGEOM_SPHERE,
        np.array([radius, 0, 0]),
        np.asarray(pos, dtype=float),
        np.eye(3).ravel(),
        np.asarray(rgba, dtype=np.float32),
    )
    scene.ngeom += 1


def render_clip_frames(
    clip: MotionClip, frames: Sequence[int], camera: str = "side", width: int = 320, height: int = 300
) -> list[np.ndarray]:
    """RGB images of the given frames, with the paddle's path so far drawn as a trail."""
    model, qslice = _scene(clip)
    data = mujoco.MjData(model)
    images = []
    with mujoco.Renderer(model, height, width) as renderer:
        for f in frames:
            data.qpos[qslice] = clip.qpos[f]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            renderer.update_scene(data, camera=camera)
            for g in range(0, f, 2):
                _add_sphere(renderer.scene, clip.paddle_pos[g], 0.008, TRAIL_RGBA)
            if 0 <= clip.contact_frame <= f:
                _add_sphere(renderer.scene, clip.paddle_pos[clip.contact_frame], 0.022, CONTACT_RGBA)
            images.append(renderer.render().copy())
    return images


def sheet_frames(clip: MotionClip, n: int = 8) -> list[int]:
    """The clip's phase frames (meta["phases"]) when it has them, else n frames spread over it."""
    phases = clip.meta.get("phases")
    if isinstance(phases, dict) and phases:
        return sorted({min(max(int(f), 0), clip.n_frames - 1) for f in phases.values()})
    frames = np.linspace(0, clip.n_frames - 1, n).round().astype(int)
    if clip.contact_frame >= 0:
        frames[np.argmin(np.abs(frames - clip.contact_frame))] = clip.contact_frame
    return sorted(set(frames.tolist()))


def write_contact_sheet(
    clip: MotionClip, path: str | Path, n: int = 8, cameras: Sequence[str] = ("side", "front")
) -> Path:
    """A PNG grid: one row per camera, n frames across, each labelled with its time (contact in red)."""
    from PIL import Image, ImageDraw

    frames = sheet_frames(clip, n)
    rows = [render_clip_frames(clip, frames, cam) for cam in cameras]
    h, w, _ = rows[0][0].shape
    title_h = 22
    sheet = Image.new("RGB", (w * len(frames), h * len(rows) + title_h), "white")
    draw = ImageDraw.Draw(sheet)
    title = f"{clip.skill}  {clip.meta.get('name', '')}  {clip.duration_s:.2f} s"
    if clip.contact_frame >= 0:
        title += f"   paddle {clip.contact_speed_mps:.1f} m/s at contact"
    draw.text((6, 5), title, fill="black")
    for r, images in enumerate(rows):
        for c, (f, img) in enumerate(zip(frames, images, strict=True)):
            sheet.paste(Image.fromarray(img), (c * w, title_h + r * h))
            colour = "red" if f == clip.contact_frame else "white"
            draw.text((c * w + 5, title_h + r * h + 4), f"{f / clip.fps:.2f} s", fill=colour)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path, suffix=".png") as tmp:
        sheet.save(tmp, format="PNG")
    return path


def write_video(clip: MotionClip, path: str | Path, fps: float = 30.0, camera: str = "side") -> Path:
    """An animated GIF of the clip at `fps`, played at real speed (written atomically)."""
    from PIL import Image

    step = max(1, round(clip.fps / fps))
    frames = list(range(0, clip.n_frames, step))
    images = [Image.fromarray(img) for img in render_clip_frames(clip, frames, camera)]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path, suffix=".gif") as tmp:
        images[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=round(1000 * step / clip.fps),
            loop=0,
        )
    return path
