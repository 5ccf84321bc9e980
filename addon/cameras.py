"""Camera rigs: a camera aimed by a Track To constraint at a target (the table's centre or the ball), or
framed from a recording (`framing.py`).

The framed rigs (FRAME_SIDE, FRAME_SERVER, FRAME_PLAYER) look a fixed way per point and stand where the
point's players, ball and (broadcast views) table just fill the frame, keyed once per point with constant
interpolation: each point begins with a cut, marked by a timeline marker bound to that point's camera
("cut point N"; behind the server that is the camera at the server's end).

The rally rig is a broadcast view from high on the side line that slides along the table after the
ball: its x (and its target's) is the ball's x scaled by RALLY_GAIN, clamped to the table, then
smoothed by a first-order lag of RALLY_LAG_S, keyed once per frame from the recording.
"""

from __future__ import annotations

import json
import math

import bpy
import numpy as np
from mathutils import Matrix

from . import bake, framing, keys, scene_parts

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
FRAMED = {"FRAME_SIDE": "SIDE", "FRAME_SERVER": "SERVER", "FRAME_PLAYER": "PLAYER"}  # preset -> framing.VIEWS
FRAMED_ROLE = "camera_frame"
CUTS_PROP = "tts_cut_markers"  # on the scene: the cut markers made (JSON [[name, frame], ...])
FOCUS_PROP = "tts_frame_focus"  # on the scene: [t0, t1] recording seconds Frame Hit tightened the framing to
SENSOR_MM = 36.0


def add_camera_rig(scene: bpy.types.Scene, preset: str, rec=None, frame_start: int = 1, player: int = 0,
                   cuts: bool = True) -> bpy.types.Object:  # fmt: skip
    """Add (or replace) the camera rig `preset` and make it the scene camera (the rally rig keyed from `rec`,
    a framed rig framed from it; `player`: whom FRAME_PLAYER is close on; `cuts`: see `update_framing`)."""
    if preset in FRAMED:
        return add_framed_rig(scene, FRAMED[preset], rec, frame_start, player, cuts)
    remove_cuts(scene)  # the framed rig's markers would switch back to its cameras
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


def _framed_cameras(scene: bpy.types.Scene) -> list[bpy.types.Object]:
    return sorted(
        (o for o in scene_parts.owned(scene) if o[scene_parts.ROLE].startswith(FRAMED_ROLE)),
        key=lambda o: o.name,
    )


def remove_cuts(scene: bpy.types.Scene) -> None:
    """Remove the cut markers an earlier framing made (by name and frame; the user's markers stay)."""
    for name, frame in json.loads(scene.get(CUTS_PROP, "[]")):
        marker = next((m for m in scene.timeline_markers if m.name == name and m.frame == frame), None)
        if marker is not None:
            scene.timeline_markers.remove(marker)
    scene[CUTS_PROP] = "[]"


def add_framed_rig(scene: bpy.types.Scene, view: str, rec=None, frame_start: int = 1, player: int = 0,
                   cuts: bool = True) -> bpy.types.Object:  # fmt: skip
    """Add (replacing any framed rig) the cameras of `view` (framing.VIEWS: one, or one per end behind the
    server), framed from `rec` (else from the table and two standing players), and make one the scene camera."""
    for obj in _framed_cameras(scene):
        _remove_camera_action(obj)
        scene_parts.remove_object(obj)
    remove_cuts(scene)
    spec = framing.VIEWS[view]
    coll = scene_parts.collection(scene, "Cameras")
    cams = []
    for end in (0, 1) if view == "SERVER" else (None,):
        name = f"TT {spec.label} Camera" + ("" if end is None else f" {end}")
        data = bpy.data.cameras.new(name)
        data.lens, data.sensor_fit, data.sensor_width = spec.lens_mm, "HORIZONTAL", SENSOR_MM
        cam = bpy.data.objects.new(name, data)
        cam[scene_parts.ROLE] = f"{FRAMED_ROLE}_{view.lower()}" + ("" if end is None else f"_{end}")
        cam["tts_view"], cam["tts_player"] = view, player if end is None else end
        coll.objects.link(cam)
        azimuth = spec.azimuth_deg[cam["tts_player"] if view != "SIDE" else 0]
        right, up, forward = framing.basis(azimuth, spec.elevation_deg)
        tan_h, tan_v = framing.half_tangents(spec.lens_mm, SENSOR_MM, _aspect(scene))
        pts = framing.padded(framing.default_points(), framing.BODY_PAD_M, right, up)
        _pose(cam, framing.place(pts, right, up, forward, tan_h, tan_v), azimuth, spec.elevation_deg)
        cams.append(cam)
    scene.camera = cams[0]
    if rec is not None:
        update_framing(scene, rec, frame_start, cuts)
    return scene.camera


def _aspect(scene: bpy.types.Scene) -> float:
    r = scene.render
    return (r.resolution_x * r.pixel_aspect_x) / (r.resolution_y * r.pixel_aspect_y)


def _euler(azimuth_deg: float, elevation_deg: float):
    return Matrix(framing.camera_matrix(azimuth_deg, elevation_deg).tolist()).to_euler("XYZ")


def _pose(cam: bpy.types.Object, location: np.ndarray, azimuth_deg: float, elevation_deg: float) -> None:
    cam.rotation_mode = "XYZ"
    cam.location = location.tolist()
    cam.rotation_euler = _euler(azimuth_deg, elevation_deg)


def update_framing(
    scene: bpy.types.Scene, rec, frame_start: int, cuts: bool = True
) -> list[bpy.types.Object]:
    """Frame the scene's framed rig (if any) on `rec`: per point (`bake.point_starts`) a key of constant
    location and rotation at the point's first whole frame, framed for the render's aspect; while one of
    its cameras is the scene camera, a cut marker bound to the point's camera there. Without `cuts` (the
    players glide back between points) one framing holds the whole recording, but behind the server,
    whose end changes. A Frame Hit window (FOCUS_PROP) gets a tighter framing of its own, the point's
    framing back after it."""
    cams = _framed_cameras(scene)
    if not cams:
        return []
    view, player = cams[0]["tts_view"], int(cams[0]["tts_player"])
    by_end = {int(c["tts_player"]): c for c in cams}
    fps = scene.render.fps / scene.render.fps_base
    t0 = float(rec.time[0])

    def first_frame(t: float) -> int:
        return int(math.ceil(float(bake.frames_of(t, t0, fps, frame_start)) - 1e-6))

    starts = bake.point_starts(rec) if cuts or view == "SERVER" else [0]
    ends = [*starts[1:], rec.n_frames]
    aspect, elevation = _aspect(scene), framing.VIEWS[view].elevation_deg
    focus = scene.get(FOCUS_PROP)
    shots: list[tuple[int, bpy.types.Object, np.ndarray, float]] = []  # (frame, camera, location, azimuth)
    points = []
    for k, (a, b) in enumerate(zip(starts, ends, strict=True)):
        samples = np.arange(a, b)
        cam = by_end[framing.server_of(rec, samples)] if view == "SERVER" else cams[0]
        where, azimuth = framing.frame_view(rec, view, samples, k, aspect, SENSOR_MM, player)
        frame = first_frame(rec.time[a])
        shots.append((frame, cam, where, azimuth))
        points.append((k, frame, cam))
        if focus is not None and rec.time[a] <= focus[0] < (rec.time[b] if b < rec.n_frames else np.inf):
            inside = samples[(rec.time[samples] >= focus[0]) & (rec.time[samples] <= focus[1])]
            if len(inside):
                tight, az = framing.frame_view(rec, view, inside, k, aspect, SENSOR_MM, player)
                shots.append((first_frame(rec.time[inside[0]]), cam, tight, az))
                back = first_frame(rec.time[inside[-1]]) + 1
                if b >= rec.n_frames or back < first_frame(rec.time[b]):
                    shots.append((back, cam, where, azimuth))
    for cam in cams:
        _remove_camera_action(cam)
    writer = keys.ActionWriter("TT Framed Camera", tag=CAMERA_TAG)
    for cam in cams:
        mine = sorted({s[0]: s for s in shots if s[1] == cam}.values(), key=lambda s: s[0])  # a frame's last
        if not mine:
            continue
        frames = np.array([s[0] for s in mine], dtype=float)
        rot = np.array([tuple(_euler(s[3], elevation)) for s in mine])
        bag = writer.bind(cam)
        writer.curves(bag, "location", frames, np.array([s[2] for s in mine]), "CONSTANT", group="Framing")
        writer.curves(bag, "rotation_euler", frames, rot, "CONSTANT", group="Framing")
        _pose(cam, mine[0][2], mine[0][3], elevation)
    remove_cuts(scene)
    if scene.camera in cams or scene.camera is None:
        scene.camera = points[0][2]
    if scene.camera in cams and len(points) > 1:
        made = []
        for k, frame, cam in points:
            marker = scene.timeline_markers.new(f"cut point {k + 1}", frame=frame)
            marker.camera = cam
            made.append([marker.name, frame])
        scene[CUTS_PROP] = json.dumps(made)
    return cams


WORLD_COLOUR = (0.36, 0.35, 0.34, 1.0)  # a dim warm-grey hall, not a black void
WORLD_ROLE = "world"


def add_world(scene: bpy.types.Scene, replace: bool = False) -> bpy.types.World | None:
    """A world for a scene that has none (renders had a black background): a soft, even warm grey that
    also lights the players from all sides. A user's own world is left alone (None), unless `replace`:
    then the scene gets the add-on's and the user's stays in the file (a fake user keeps it)."""
    current = scene.world
    if current is not None and (current.get("tts_role") == WORLD_ROLE or not replace):
        return None
    if current is not None:
        current.use_fake_user = True
    world = next((w for w in bpy.data.worlds if w.get("tts_role") == WORLD_ROLE and w.library is None), None)
    if world is not None:
        scene.world = world
        return world
    world = bpy.data.worlds.new("TT World")
    world.color = WORLD_COLOUR[:3]  # Workbench and the viewport
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True  # always on from 5.0, where the property is deprecated
    background = world.node_tree.nodes.get("Background") if world.node_tree is not None else None
    if background is not None:  # Cycles and EEVEE
        background.inputs["Color"].default_value = WORLD_COLOUR
        background.inputs["Strength"].default_value = 0.6
    world["tts_role"] = WORLD_ROLE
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
