"""Write a skill clip (the motion library's .npz, docs/motions.md) from joint angles: never imports bpy.

Forward kinematics runs on sim_backend's humanoid with MuJoCo, so with a window this file runs as a
child process of Blender's Python (`python clip_writer.py request.json`, as worker.py does); under
`blender -b` it may run in-process. The archive's constants and writer are sim_backend.skill.clip_format's
(fields, dtypes, meta keys, the contact summary), the same as the motion library's.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

try:  # a module of the add-on: its own copy of sim_backend
    from .backend import ensure_sim_backend

    ensure_sim_backend()
except ImportError:  # run as a child script (`python clip_writer.py job`): sim_backend is on the path
    pass

# The clip format and the paddle's face normal, shared with the backend (numpy only, no MuJoCo).
from sim_backend.skill.clip_format import (  # noqa: E402
    FLOAT32_ARRAYS,
    FOOTWORK,
    FORMAT_VERSION,
    MIN_FPS,
    paddle_normal,
    write_archive,
)

# A foot is planted while it is within this of its lowest height in the clip and nearly still.
PLANTED_HEIGHT_M = 0.01
PLANTED_SPEED_MPS = 0.3


def forward_kinematics(config, qpos: np.ndarray) -> dict[str, np.ndarray]:
    """Body positions (T, 15, 3), paddle position (T, 3) and quaternion (T, 4) of the humanoid at qpos."""
    import mujoco

    from sim_backend.world.body_world import build_body_world

    world = build_body_world([config])
    player = world.players[0]
    data = mujoco.MjData(world.model)
    t = len(qpos)
    body_pos, paddle_pos, paddle_quat = np.empty((t, 15, 3)), np.empty((t, 3)), np.empty((t, 4))
    for f in range(t):
        data.qpos[player.root_qpos] = qpos[f, :7]
        data.qpos[player.joint_qpos] = qpos[f, 7:]
        mujoco.mj_kinematics(world.model, data)
        body_pos[f] = data.xpos[player.body_ids]
        paddle_pos[f] = data.site_xpos[player.paddle_site_id]
        mujoco.mju_mat2Quat(paddle_quat[f], data.site_xmat[player.paddle_site_id])
    flip = np.cumprod(np.where(np.sum(paddle_quat[1:] * paddle_quat[:-1], axis=1) < 0, -1.0, 1.0))
    paddle_quat[1:] *= flip[:, None]
    return {"body_pos": body_pos, "paddle_pos": paddle_pos, "paddle_quat": paddle_quat}


def foot_contact(body_pos: np.ndarray, fps: float) -> np.ndarray:
    """(T, 2) right, left foot planted: low (near its lowest in the clip) and slow."""
    feet = body_pos[:, [11, 14]]  # BODY_NAMES: right_foot, left_foot
    low = feet[..., 2] - feet[..., 2].min(axis=0) < PLANTED_HEIGHT_M
    speed = np.linalg.norm(np.gradient(feet, 1.0 / fps, axis=0), axis=-1)
    return low & (speed < PLANTED_SPEED_MPS)


def build_clip(request: dict[str, Any], qpos: np.ndarray) -> tuple[dict[str, np.ndarray], list[str]]:
    """The clip's fields from `qpos` (T, 38) and the request; and notes on what was adjusted."""
    from sim_backend.skill.catalog import SKILLS
    from sim_backend.world.body_world import stance_x_m
    from sim_backend.world.humanoid import BODY_NAMES, PlayerConfig, joint_names, joint_ranges_rad

    fps, skill = float(request["fps"]), str(request["skill"])
    if fps < MIN_FPS:
        raise ValueError(f"fps {fps:g}: clips need at least {MIN_FPS:g} frames per second")
    if skill not in (*SKILLS, *FOOTWORK):
        raise ValueError(f"skill {skill!r}: expected one of {', '.join((*SKILLS, *FOOTWORK))}")
    config = PlayerConfig(request["handedness"], float(request["height_m"]))
    names = list(joint_names(config))
    if request["joint_names"] != names:
        raise ValueError("joint names: the add-on's hinge list disagrees with sim_backend's humanoid")
    qpos = np.array(qpos, dtype=float)
    if qpos.ndim != 2 or qpos.shape[1] != 38 or len(qpos) < 2:
        raise ValueError(f"qpos: shape {qpos.shape}, expected (T >= 2, 38)")
    notes = []
    lo, hi = joint_ranges_rad(config).T
    clamped = np.clip(qpos[:, 7:], lo, hi)
    over = np.abs(clamped - qpos[:, 7:]).max(axis=0)
    if over.max() > 1e-9:
        worst = np.argsort(over)[::-1][: int((over > 1e-9).sum())]
        notes.append(
            "clamped to joint limits: "
            + ", ".join(f"{names[j]} (by up to {np.degrees(over[j]):.1f} deg)" for j in worst[:5])
        )
    qpos[:, 7:] = clamped
    if request.get("recentre", True):
        qpos[:, :2] -= qpos[0, :2] - np.array([stance_x_m(0), 0.0])
    fk = forward_kinematics(config, qpos)
    paddle_vel = np.gradient(fk["paddle_pos"], 1.0 / fps, axis=0)
    meta = {
        "format_version": FORMAT_VERSION,
        "name": request.get("name", ""),
        "handedness": config.handedness,
        "height_m": config.height_m,
        "joint_names": names,
        "body_names": list(BODY_NAMES),
        "generator": {
            "name": "tabletennis_sim add-on: Export Skill Clip",
            "params": request.get("source", {}),
        },
        "frame": "body world, player 0: pelvis near x = -1.82 m facing +x, z up, metres",
    }
    contact = -1
    if skill not in FOOTWORK:
        contact = int(request["contact_frame"])
        if contact < 0:  # not given: where the paddle is fastest
            contact = int(np.argmax(np.linalg.norm(paddle_vel, axis=1)))
        if not 0 <= contact < len(qpos):
            raise ValueError(f"contact frame {contact}: the clip has frames 0-{len(qpos) - 1}")
        f32 = {k: np.asarray(v, dtype=np.float32).astype(float) for k, v in fk.items()}
        meta["contact"] = {
            "frame": contact,
            "paddle_pos": f32["paddle_pos"][contact].tolist(),
            "paddle_normal": paddle_normal(f32["paddle_quat"][contact]).tolist(),
            "paddle_vel": paddle_vel[contact].astype(np.float32).astype(float).tolist(),
            "paddle_speed_mps": float(np.linalg.norm(paddle_vel[contact])),
        }
    fields = {
        "fps": np.float64(fps),
        "qpos": qpos,
        "body_pos": fk["body_pos"],
        "paddle_pos": fk["paddle_pos"],
        "paddle_quat": fk["paddle_quat"],
        "paddle_vel": paddle_vel,
        "foot_contact": foot_contact(fk["body_pos"], fps),
        "skill": np.str_(skill),
        "contact_frame": np.int64(contact),
        "meta": np.str_(json.dumps(meta, sort_keys=True)),
    }
    return {
        k: (np.asarray(v, dtype=np.float32) if k in FLOAT32_ARRAYS else v) for k, v in fields.items()
    }, notes


def write_clip(request: dict[str, Any], qpos: np.ndarray, out: str | Path) -> list[str]:
    """Build the clip and write it atomically (a deflated .npz like the library's); returns the notes."""
    fields, notes = build_clip(request, qpos)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_archive(out, fields)
    return notes


def write_clip_in_child(
    request: dict[str, Any], qpos: np.ndarray, out: Path, env: dict[str, str]
) -> list[str]:
    """Run write_clip in a child process of this Python (MuJoCo stays out of Blender's process)."""
    job = out.with_name(f".{out.name}.job.npz")
    np.savez(job, qpos=qpos, request=np.str_(json.dumps(request)), out=np.str_(str(out)))
    try:
        done = subprocess.run(
            [sys.executable, str(Path(__file__)), str(job)],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
        )
    finally:
        job.unlink(missing_ok=True)
    lines = done.stdout.splitlines()
    errors = [line[6:] for line in lines if line.startswith("error ")]
    if done.returncode != 0 or errors:
        raise ValueError(
            errors[0] if errors else f"clip writer exited {done.returncode}: {done.stderr[-500:]}"
        )
    return [line[5:] for line in lines if line.startswith("note ")]


def _main(argv: list[str]) -> int:
    with np.load(argv[0], allow_pickle=False) as job:
        qpos, request, out = job["qpos"], json.loads(str(job["request"])), str(job["out"])
    try:
        notes = write_clip(request, qpos, out)
    except Exception as e:  # reported to the add-on
        print(f"error {type(e).__name__}: {e}", flush=True)
        return 1
    for note in notes:
        print(f"note {note}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
