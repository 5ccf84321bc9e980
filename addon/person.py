"""A person's paddle from a Blender object: its world matrix sampled at the simulation rate, as a pose file.

An animator keys (or constrains) an object of their own, e.g. an empty in a character's hand, whose
origin is the blade's centre and whose local +z is the forehand face's normal (the paddle frame of
sim_backend.world.paddle). Simulation time t is frame `frame_start + t * fps` (the bake's mapping), so
the simulated paddle is where the object is at every frame of the bake. The samples run from the bake's
first frame to the scene's end frame; the simulated paddle then holds the last pose. They are written as
a CSV pose file next to the recording (a JSON request on the child's command line could not hold them).
"""

from __future__ import annotations

import re
from pathlib import Path

import bpy

from .backend import ensure_sim_backend

PERSON_KIND = "person"


def bake_fps(settings, scene: bpy.types.Scene) -> float:
    """The frame rate the bake will use: the chosen one, else the scene's."""
    if settings.frame_rate != "SCENE":
        return float(settings.frame_rate)
    return scene.render.fps / scene.render.fps_base


def sample_object(
    scene: bpy.types.Scene, obj: bpy.types.Object, rate_hz: float, frame_start: int, fps: float
) -> tuple[list[float], list[tuple], list[tuple]]:
    """Times (s), world positions and world rotations (w, x, y, z) of `obj` every 1 / rate_hz seconds from
    `frame_start` to the scene's end frame (at least one sample); the current frame is restored."""
    n = max(1, int((scene.frame_end - frame_start) / fps * rate_hz + 1e-9) + 1)
    keep = (scene.frame_current, scene.frame_subframe)
    times, positions, rotations = [], [], []
    previous = None
    try:
        for k in range(n):
            t = k / rate_hz
            frame = frame_start + t * fps
            whole = int(frame // 1)
            scene.frame_set(whole, subframe=frame - whole)
            location, rotation, _scale = obj.matrix_world.decompose()
            q = (rotation.w, rotation.x, rotation.y, rotation.z)
            if previous is not None and sum(a * b for a, b in zip(previous, q, strict=True)) < 0:
                q = tuple(-c for c in q)  # one hemisphere throughout (the file is read the same either way)
            previous = q
            times.append(t)
            positions.append(tuple(location))
            rotations.append(q)
    finally:
        scene.frame_set(keep[0], subframe=keep[1])
    return times, positions, rotations


def poses_path(recording: Path, player: int) -> Path:
    """Where player `player`'s sampled poses are written: beside the recording."""
    return recording.with_name(f"{recording.stem}.person{player}.csv")


def write_person_poses(scene: bpy.types.Scene, settings, request: dict, recording: Path) -> list[str]:
    """Sample each person player's object into its pose file and name it in `request`; what stops it."""
    ensure_sim_backend()
    from sim_backend.io.poses import PoseError, load_poses, write_poses_csv

    problems = []
    fps = bake_fps(settings, scene)
    for i, player in enumerate((settings.player_0, settings.player_1)):
        if player.kind != PERSON_KIND:
            continue
        obj = player.person_object
        if obj is None:
            problems.append(f"player {i}: a Person (object) needs the object whose motion drives its paddle")
            continue
        times, positions, rotations = sample_object(scene, obj, settings.rate_hz, settings.frame_start, fps)
        path = poses_path(recording, i)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_poses_csv(path, times, positions, rotations)
        try:
            load_poses(path)
        except PoseError as e:
            problems.append(f"player {i} ({obj.name!r}): {_with_frame(str(e), settings, fps)}")
            continue
        request["players"][i]["poses"] = str(path)
    return problems


def _with_frame(message: str, settings, fps: float) -> str:
    """A pose file's error with the frame its line was sampled at (line 2 is the first sample)."""
    found = re.search(r", line (\d+):", message)
    if found is None:
        return message
    t = (int(found.group(1)) - 2) / settings.rate_hz
    return f"{message} (frame {settings.frame_start + t * fps:g})"
