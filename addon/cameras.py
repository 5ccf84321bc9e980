"""Camera rigs: a camera aimed by a Track To constraint at a target (the table's centre or the ball).

The rally rig is a broadcast view from high on the side line that slides along the table after the
ball: its x (and its target's) is the ball's x scaled by RALLY_GAIN, clamped to the table, then
smoothed by a first-order lag of RALLY_LAG_S, keyed once per frame from the recording.
"""

from __future__ import annotations

import bpy
import numpy as np

from . import keys, scene_parts

# Preset: (camera location, lens mm, aim at "table", "ball" or "rally").
RIGS: dict[str, tuple[tuple[float, float, float], float, str]] = {
    "BROADCAST": ((-5.6, 0.0, 2.9), 40.0, "table"),
    "SIDE": ((0.0, -5.2, 1.45), 35.0, "table"),
    "BEHIND": ((-3.4, 0.35, 1.55), 32.0, "table"),
    "FOLLOW": ((0.6, -4.2, 1.6), 45.0, "ball"),
    "RALLY": ((0.0, -6.4, 3.1), 38.0, "rally"),
}
RALLY_GAIN = 0.6  # how much of the ball's x the camera follows
RALLY_LAG_S = 0.6  # time constant of the follow (larger: smoother, later)
RALLY_TARGET_Z_M = 0.9
CAMERA_TAG = "tts_camera"


def add_camera_rig(scene: bpy.types.Scene, preset: str, rec=None, frame_start: int = 1) -> bpy.types.Object:
    """Add (or replace) the camera rig `preset` and make it the scene camera (the rally rig keyed from `rec`)."""
    location, lens, aim = RIGS[preset]
    role = f"camera_{preset.lower()}"
    for obj in scene_parts.owned(scene):
        if obj[scene_parts.ROLE] in (role, f"{role}_target"):
            _remove_camera_action(obj)
            scene_parts.remove_object(obj)
    coll = scene_parts.collection(scene, "Cameras")
    target = scene_parts.find(scene, "ball") if aim == "ball" else None
    if target is None:
        target = bpy.data.objects.new(f"TT {preset.title()} Target", None)
        target.location = (0.0, 0.0, RALLY_TARGET_Z_M if aim == "rally" else 0.8)
        target.empty_display_size = 0.2
        target[scene_parts.ROLE] = f"{role}_target"
        coll.objects.link(target)
    cam_data = bpy.data.cameras.new(f"TT {preset.title()} Camera")
    cam_data.lens = lens
    cam = bpy.data.objects.new(f"TT {preset.title()} Camera", cam_data)
    cam.location = location
    cam[scene_parts.ROLE] = role
    coll.objects.link(cam)
    track = cam.constraints.new("TRACK_TO")
    track.target = target
    track.track_axis = "TRACK_NEGATIVE_Z"
    track.up_axis = "UP_Y"
    scene.camera = cam
    if aim == "rally" and rec is not None:
        update_rally_camera(scene, rec, frame_start)
    return cam


def rally_follow_x(time_s: np.ndarray, ball_x: np.ndarray, half_length_m: float) -> np.ndarray:
    """The rally camera's x at each recording time: lagged, scaled and clamped ball x."""
    goal = np.clip(RALLY_GAIN * np.asarray(ball_x, dtype=float), -half_length_m, half_length_m)
    alpha = 1.0 - np.exp(-np.diff(time_s) / RALLY_LAG_S)
    out = np.empty_like(goal)
    out[0] = goal[0]
    for k in range(1, len(goal)):  # a recurrence; 7k steps a minute at 120 Hz
        out[k] = out[k - 1] + alpha[k - 1] * (goal[k] - out[k - 1])
    return out


def _remove_camera_action(obj: bpy.types.Object) -> None:
    anim = obj.animation_data
    if anim is not None and anim.action is not None and anim.action.get(CAMERA_TAG):
        action = anim.action
        anim.action = None
        if action.users == 0:
            bpy.data.actions.remove(action)


def update_rally_camera(scene: bpy.types.Scene, rec, frame_start: int) -> bpy.types.Object | None:
    """Key the rally rig (if the scene has one) to follow `rec`: one Action, a key per frame, in bulk."""
    cam = scene_parts.find(scene, "camera_rally")
    target = scene_parts.find(scene, "camera_rally_target")
    if cam is None or target is None:
        return None
    half_length = float(rec.meta["arena"]["table"]["length_m"]) / 2
    fps = scene.render.fps / scene.render.fps_base
    follow = rally_follow_x(rec.time, rec.ball_pos[:, 0], half_length)
    n = int(np.floor((rec.time[-1] - rec.time[0]) * fps)) + 1
    frames = frame_start + np.arange(n, dtype=float)
    x = np.interp(rec.time[0] + (frames - frame_start) / fps, rec.time, follow)
    for obj in (cam, target):
        _remove_camera_action(obj)
    writer = keys.ActionWriter("TT Rally Camera", tag=CAMERA_TAG)
    (cx, cy, cz), _, _ = RIGS["RALLY"]
    for obj, y, z in ((cam, cy, cz), (target, 0.0, RALLY_TARGET_Z_M)):
        bag = writer.bind(obj)
        loc = np.column_stack([x, np.full(n, y), np.full(n, z)])
        writer.curves(bag, "location", frames, loc, group="Follow")
    return cam


WORLD_COLOUR = (0.36, 0.35, 0.34, 1.0)  # a dim warm-grey hall, not a black void


def add_world(scene: bpy.types.Scene) -> bpy.types.World | None:
    """A world for a scene that has none (renders had a black background): a soft, even warm grey that
    also lights the players from all sides. A user's own world is left alone (None)."""
    if scene.world is not None:
        return None
    world = bpy.data.worlds.new("TT World")
    world.color = WORLD_COLOUR[:3]  # Workbench and the viewport
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True  # always on from 5.0, where the property is deprecated
    background = world.node_tree.nodes.get("Background") if world.node_tree is not None else None
    if background is not None:  # Cycles and EEVEE
        background.inputs["Color"].default_value = WORLD_COLOUR
        background.inputs["Strength"].default_value = 0.6
    world["tts_role"] = "world"
    scene.world = world
    return world


def add_light(scene: bpy.types.Scene) -> bpy.types.Object:
    """A sun over the table (replaced when called again), so Cycles renders are lit."""
    old = scene_parts.find(scene, "light_sun")
    if old is not None:
        scene_parts.remove_object(old)
    light = bpy.data.lights.new("TT Sun", "SUN")
    light.energy = 3.0
    obj = bpy.data.objects.new("TT Sun", light)
    obj.rotation_euler = (0.6, 0.2, 0.4)
    obj[scene_parts.ROLE] = "light_sun"
    scene_parts.collection(scene, "Cameras").objects.link(obj)
    return obj
