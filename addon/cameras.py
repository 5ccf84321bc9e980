"""Camera rigs: a camera aimed by a Track To constraint at a target (the table's centre or the ball)."""

from __future__ import annotations

import bpy

from . import scene_parts

# Preset: (camera location, lens mm, aim at "table" or "ball").
RIGS: dict[str, tuple[tuple[float, float, float], float, str]] = {
    "BROADCAST": ((-5.6, 0.0, 2.9), 40.0, "table"),
    "SIDE": ((0.0, -5.2, 1.45), 35.0, "table"),
    "BEHIND": ((-3.4, 0.35, 1.55), 32.0, "table"),
    "FOLLOW": ((0.6, -4.2, 1.6), 45.0, "ball"),
}


def add_camera_rig(scene: bpy.types.Scene, preset: str) -> bpy.types.Object:
    """Add (or replace) the camera rig `preset` and make it the scene camera."""
    location, lens, aim = RIGS[preset]
    role = f"camera_{preset.lower()}"
    for obj in scene_parts.owned(scene):
        if obj[scene_parts.ROLE] in (role, f"{role}_target"):
            scene_parts.remove_object(obj)
    coll = scene_parts.collection(scene, "Cameras")
    target = scene_parts.find(scene, "ball") if aim == "ball" else None
    if target is None:
        target = bpy.data.objects.new(f"TT {preset.title()} Target", None)
        target.location = (0.0, 0.0, 0.8)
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
    return cam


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
