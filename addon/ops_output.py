"""Output operators: camera rigs, rendering, USD export (Blender's exporter) and skill clips."""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np

from . import bake, cameras, clip_export, clip_writer, glide_back, prefs, props, rig, scene_parts, worker
from .backend import ensure_sim_backend, load_recording
from .ops import character_targets, recording_path

# A skill clip's window around the contact (seconds before, after).
CLIP_WINDOW_S = (0.6, 0.4)


def configure_render(scene: bpy.types.Scene, engine: str, samples: int) -> None:
    """Engine and its quality settings (Cycles on the CPU at `samples`; Workbench in material colours)."""
    scene.render.engine = engine
    if engine == "CYCLES":
        scene.cycles.samples = samples
        scene.cycles.device = "CPU"
        scene.cycles.use_denoising = False
    elif engine == "BLENDER_WORKBENCH":
        scene.display.shading.light = "STUDIO"
        scene.display.shading.color_type = "MATERIAL"


def engine_id(engine: str) -> str:
    """The EEVEE enum differs between versions (BLENDER_EEVEE_NEXT in 4.2-4.5, BLENDER_EEVEE from 5.0)."""
    items = bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items.keys()
    if engine == "BLENDER_EEVEE" and engine not in items and "BLENDER_EEVEE_NEXT" in items:
        return "BLENDER_EEVEE_NEXT"
    return engine


def _set_output(scene: bpy.types.Scene, media: str, file_format: str) -> None:
    settings = scene.render.image_settings
    if "media_type" in settings.bl_rna.properties:  # Blender 5.0+ chooses image or video first
        settings.media_type = media
    settings.file_format = file_format


class TABLETENNIS_OT_add_camera(bpy.types.Operator):
    """Add the chosen camera rig (replacing the same rig made earlier) and make it the scene camera"""

    bl_idname = "tabletennis.add_camera"
    bl_label = "Add Camera Rig"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        settings = context.scene.tabletennis
        rec = None
        path = recording_path(settings)
        framed = settings.camera_rig in cameras.FRAMED
        if framed or cameras.RIGS[settings.camera_rig][2] == "rally":
            if not path.exists() and not framed:
                self.report({"ERROR"}, f"The rally camera follows a recording: {path} does not exist yet")
                return {"CANCELLED"}
            try:
                rec = load_recording(path) if path.exists() else None  # framed rigs: framed on it when there
            except (OSError, ValueError) as e:
                self.report({"ERROR"}, str(e))
                return {"CANCELLED"}
        cuts = settings.between_points == "CUT"
        if rec is not None and not cuts:
            rec = glide_back.glide_back(rec)
        cameras.add_camera_rig(
            context.scene, settings.camera_rig, rec, settings.frame_start, settings.camera_player, cuts
        )
        return {"FINISHED"}


class TABLETENNIS_OT_render(bpy.types.Operator):
    """Render the current frame (or the animation) with the chosen engine into the output folder"""

    bl_idname = "tabletennis.render"
    bl_label = "Render"
    bl_options = {"REGISTER"}

    animation: bpy.props.BoolProperty(
        name="Animation", description="Render the whole frame range", default=False
    )

    def execute(self, context):
        scene = context.scene
        settings = scene.tabletennis
        if scene.camera is None:
            cameras.add_camera_rig(scene, settings.camera_rig, player=settings.camera_player)
        configure_render(scene, engine_id(settings.render_engine), settings.render_samples)
        folder = Path(bpy.path.abspath(settings.render_path or "//render/"))
        folder.mkdir(parents=True, exist_ok=True)
        if self.animation:
            scene.render.filepath = str(folder / "frame_")
            if settings.render_format == "FFMPEG":
                _set_output(scene, "VIDEO", "FFMPEG")
                scene.render.ffmpeg.format, scene.render.ffmpeg.codec = "MPEG4", "H264"
                scene.render.filepath = str(folder / "match_")
            else:
                _set_output(scene, "IMAGE", "PNG")
            # With a window, INVOKE keeps the interface live; under -b it renders synchronously.
            bpy.ops.render.render("EXEC_DEFAULT" if bpy.app.background else "INVOKE_DEFAULT", animation=True)
            settings.status = f"Rendering frames {scene.frame_start}-{scene.frame_end} into {folder}"
        else:
            _set_output(scene, "IMAGE", "PNG")
            scene.render.filepath = str(folder / f"frame_{scene.frame_current:04d}.png")
            bpy.ops.render.render(write_still=True)
            settings.status = f"Rendered {scene.render.filepath}"
        self.report({"INFO"}, settings.status)
        return {"FINISHED"}


def _point_frames(scene: bpy.types.Scene, rec, frame_start: int) -> list[tuple[int, int]]:
    """Each point's whole frames (first, last) as baked: from its first frame to the frame before the next
    point's first (the cut)."""
    fps = scene.render.fps / scene.render.fps_base
    segments = bake.point_segments(rec, lambda t: bake.frames_of(t, float(rec.time[0]), fps, frame_start))
    firsts = [int(np.ceil(a - 1e-6)) for a, _ in segments]
    lasts = [f - 1 for f in firsts[1:]] + [int(np.floor(segments[-1][1] + 1e-6))]
    return list(zip(firsts, lasts, strict=True))


def _recording_or_report(op, settings):
    """The scene's recording, or None after the operator has reported why it cannot be read."""
    try:
        return load_recording(recording_path(settings))
    except (OSError, ValueError) as e:
        op.report({"ERROR"}, str(e))
        return None


class TABLETENNIS_OT_render_rally(bpy.types.Operator):
    """Render one rally (point) of the recording: the frame range set to its frames, then Render Animation"""

    bl_idname = "tabletennis.render_rally"
    bl_label = "Render Rally"
    bl_options = {"REGISTER"}

    rally: bpy.props.IntProperty(name="Rally", description="Which rally, 1 = the first", default=1, min=1)

    def execute(self, context):
        scene = context.scene
        settings = scene.tabletennis
        rec = _recording_or_report(self, settings)
        if rec is None:
            return {"CANCELLED"}
        points = _point_frames(scene, rec, settings.frame_start)
        if self.rally > len(points):
            self.report({"ERROR"}, f"rally {self.rally}: the recording has {len(points)}")
            return {"CANCELLED"}
        scene.frame_start, scene.frame_end = points[self.rally - 1]
        return bpy.ops.tabletennis.render(animation=True)


class TABLETENNIS_OT_frame_hit(bpy.types.Operator):
    """Frame one hit: the frame range becomes 0.6 s before to 0.4 s after it (within its point), the current frame the hit's, and a framed camera tightens to what that window holds"""

    bl_idname = "tabletennis.frame_hit"
    bl_label = "Frame Hit"
    bl_options = {"REGISTER", "UNDO"}

    hit_index: bpy.props.IntProperty(
        name="Hit", description="Which hit of the recording (0 = first)", default=0, min=0
    )

    def execute(self, context):
        scene = context.scene
        settings = scene.tabletennis
        rec = _recording_or_report(self, settings)
        if rec is None:
            return {"CANCELLED"}
        hits = [e for e in rec.events if e["kind"] == "hit"]
        if not 0 <= self.hit_index < len(hits):
            self.report({"ERROR"}, f"hit {self.hit_index}: the recording has {len(hits)} hits")
            return {"CANCELLED"}
        t = float(hits[self.hit_index]["t"])
        starts = rec.time[bake.point_starts(rec)]
        k = int(np.searchsorted(starts, t, side="right") - 1)
        end = float(starts[k + 1] - 1e-6) if k + 1 < len(starts) else float(rec.time[-1])
        before, after = CLIP_WINDOW_S
        t0, t1 = max(t - before, float(starts[k])), min(t + after, end)
        scene[cameras.FOCUS_PROP] = [t0, t1]
        if settings.between_points == "GLIDE":
            rec = glide_back.glide_back(rec)
        framed = cameras.update_framing(scene, rec, settings.frame_start, settings.between_points == "CUT")
        fps = scene.render.fps / scene.render.fps_base

        def frame(x: float) -> float:
            return float(bake.frames_of(x, float(rec.time[0]), fps, settings.frame_start))

        scene.frame_start, scene.frame_end = int(np.ceil(frame(t0) - 1e-6)), int(np.floor(frame(t1) + 1e-6))
        scene.frame_set(int(round(frame(t))))
        settings.status = f"Hit {self.hit_index} at frame {scene.frame_current}, frames {scene.frame_start}-{scene.frame_end}"
        if not framed:
            settings.status += " (no framed camera: add one to frame the hit)"
        self.report({"INFO"}, settings.status)
        return {"FINISHED"}


class TABLETENNIS_OT_export_usd(bpy.types.Operator):
    """Export the baked scene as animated USD with Blender's own USD exporter"""

    bl_idname = "tabletennis.export_usd"
    bl_label = "Export USD"
    bl_options = {"REGISTER"}

    filepath: bpy.props.StringProperty(
        name="File", description="USD file to write", subtype="FILE_PATH", default="//table_tennis.usdc"
    )

    def execute(self, context):
        path = bpy.path.abspath(self.filepath)
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        bpy.ops.wm.usd_export(filepath=path, export_animation=True, selected_objects_only=False)
        context.scene.tabletennis.status = f"Exported {path}"
        return {"FINISHED"}


def _write_clip(context, request: dict, qpos: np.ndarray, filepath: str) -> tuple[Path, list[str]]:
    """Write a library clip (named after its file): in this process under -b, else in a child."""
    path = Path(bpy.path.abspath(filepath))
    request["name"] = path.stem
    preferences = prefs.preferences(context)
    ensure_sim_backend()
    if bpy.app.background and (preferences is None or preferences.background_in_process):
        return path, clip_writer.write_clip(request, qpos, path)
    return path, clip_writer.write_clip_in_child(request, qpos, path, worker.child_environment())


def skill_clip(rec, hit_index: int) -> tuple[dict, np.ndarray]:
    """The clip writer's request and qpos (T, 38) for a humanoid's stroke around the `hit_index`-th hit.

    A player on the +x side is turned half a turn into the library's frame (player 0's, facing +x);
    clip_writer recentres it on player 0's stance.
    """
    hits = [e for e in rec.events if e["kind"] == "hit"]
    if not 0 <= hit_index < len(hits):
        raise ValueError(f"hit {hit_index}: the recording has {len(hits)} hits")
    hit = hits[hit_index]
    player = hit["player"]
    info = rec.meta["players"][player]
    if info["kind"] != "humanoid":
        raise ValueError(f"hit {hit_index} was played by a {info['kind']} player: only humanoids make clips")
    if not hit.get("skill"):
        raise ValueError(
            f"hit {hit_index} has no skill (a serve or an unlabelled shot): nothing to label the clip with"
        )
    before, after = CLIP_WINDOW_S
    keep = (rec.time >= hit["t"] - before) & (rec.time <= hit["t"] + after)
    frames = np.flatnonzero(keep)
    contact = int(np.argmin(np.abs(rec.time[frames] - hit["t"])))
    qpos = np.array(rec.qpos[player][frames], dtype=float)
    if player == 1:
        qpos[:, 0:2] *= -1.0  # a half turn about z: (x, y) -> (-x, -y), (w, x, y, z) -> (-z, -y, x, w)
        w, x, y, z = qpos[:, 3].copy(), qpos[:, 4].copy(), qpos[:, 5].copy(), qpos[:, 6].copy()
        qpos[:, 3], qpos[:, 4], qpos[:, 5], qpos[:, 6] = -z, -y, x, w
    request = {
        "fps": float(rec.meta["rate_hz"]),
        "skill": hit["skill"],
        "handedness": info["handedness"],
        "height_m": float(info.get("height_m", 1.75)),
        "joint_names": list(info["joint_names"][1:]),
        "contact_frame": contact,
        "recentre": True,
        "source": {
            "recording": {k: rec.meta[k] for k in ("seed", "versions", "created_utc") if k in rec.meta},
            "hit": {k: hit[k] for k in ("t", "player", "skill", "target") if k in hit},
        },
    }
    return request, qpos


class TABLETENNIS_OT_export_clip(bpy.types.Operator):
    """Write a humanoid's simulated stroke around one hit as a clip of the motion library (.npz)"""

    bl_idname = "tabletennis.export_clip"
    bl_label = "Export Skill Clip"
    bl_options = {"REGISTER"}

    hit_index: bpy.props.IntProperty(
        name="Hit", description="Which hit of the recording (0 = first)", default=0, min=0
    )
    filepath: bpy.props.StringProperty(
        name="File", description="Clip file to write", subtype="FILE_PATH", default="//clip.npz"
    )

    def execute(self, context):
        settings = context.scene.tabletennis
        try:
            request, qpos = skill_clip(load_recording(recording_path(settings)), self.hit_index)
            path, notes = _write_clip(context, request, qpos, self.filepath)
        except (OSError, ValueError) as e:
            settings.status = f"Clip not written: {e}"
            self.report({"ERROR"}, settings.status)
            return {"CANCELLED"}
        for note in notes:
            self.report({"WARNING"}, note)
        settings.status = f"Wrote clip {path} ({len(qpos)} frames)"
        return {"FINISHED"}


class TABLETENNIS_OT_export_action_clip(bpy.types.Operator):
    """Turn a player's keyframed action (built-in rig, or your rig through its bone map) into a skill clip"""

    bl_idname = "tabletennis.export_action_clip"
    bl_label = "Export Skill Clip from Action"
    bl_options = {"REGISTER"}

    player: bpy.props.EnumProperty(
        name="Player",
        description="Whose rig to read: the player's own rig if set, else its built-in character",
        items=(("0", "Player 0", "Player 0's rig"), ("1", "Player 1", "Player 1's rig")),
        default="0",
    )
    skill: bpy.props.EnumProperty(
        name="Skill",
        description="What the clip shows: a stroke (with a contact) or a footwork pattern",
        items=(
            *props.SKILLS,
            *(
                (f, f.replace("_", " ").capitalize(), f"Footwork: {f.replace('_', ' ')}")
                for f in clip_writer.FOOTWORK
            ),
        ),
        default="forehand_drive",
    )
    contact_frame: bpy.props.FloatProperty(
        name="Contact frame",
        description="Scene frame at which the paddle meets the ball (negative: where the paddle is fastest)",
        default=-1.0,
    )
    fps: bpy.props.FloatProperty(
        name="Clip rate",
        description="Frames per second of the clip (60 or more)",
        default=60.0,
        min=60.0,
        max=1200.0,
    )
    frame_start: bpy.props.IntProperty(
        name="From frame",
        description="First scene frame of the clip (negative: the scene's start)",
        default=-1,
    )
    frame_end: bpy.props.IntProperty(
        name="To frame", description="Last scene frame of the clip (negative: the scene's end)", default=-1
    )
    recentre: bpy.props.BoolProperty(
        name="Recentre",
        description="Move the clip so its first pelvis position is player 0's ready stance (x = -1.82 m, y = 0)",
        default=True,
    )
    filepath: bpy.props.StringProperty(
        name="File", description="Clip file to write", subtype="FILE_PATH", default="//stroke.npz"
    )

    def execute(self, context):
        scene = context.scene
        refused = props.non_finite(self.properties, "Export Skill Clip")
        if refused:
            scene.tabletennis.status = "Clip not written: " + "; ".join(refused)
            self.report({"ERROR"}, scene.tabletennis.status)
            return {"CANCELLED"}
        try:
            request, qpos = self._sample(context)
            path, notes = _write_clip(context, request, qpos, self.filepath)
        except (OSError, ValueError) as e:
            scene.tabletennis.status = f"Clip not written: {e}"
            self.report({"ERROR"}, scene.tabletennis.status)
            return {"CANCELLED"}
        for note in notes:
            self.report({"WARNING"}, note)
        scene.tabletennis.status = f"Wrote clip {path} ({len(qpos)} frames)"
        self.report({"INFO"}, scene.tabletennis.status)
        return {"FINISHED"}

    def _sample(self, context) -> tuple[dict, np.ndarray]:
        scene = context.scene
        settings = scene.tabletennis
        index = int(self.player)
        player = (settings.player_0, settings.player_1)[index]
        target = character_targets(settings).get(index)
        if target is not None:
            arm, builtin = target.armature, False
            bone_map = rig.resolve_bone_map(arm, target.bone_map, target.custom_map)
            handedness, height = player.handedness, player.height_m
        else:
            arm, builtin = scene_parts.find(scene, f"rig_{index}"), True
            if arm is None:
                raise ValueError(
                    f"player {index} has no rig: pick one in Players, or bake the built-in character"
                )
            bone_map = dict(rig.BONE_MAPS["BUILTIN"])
            handedness = arm.get("tts_handedness", player.handedness)
            height = float(arm.get("tts_height_m", player.height_m))
        scene_fps = scene.render.fps / scene.render.fps_base
        start = scene.frame_start if self.frame_start < 0 else self.frame_start
        end = scene.frame_end if self.frame_end < 0 else self.frame_end
        if end <= start:
            raise ValueError(f"frame range {start}-{end}: the clip needs at least two frames")
        step = scene_fps / self.fps
        frames = start + step * np.arange(int(np.floor((end - start) / step + 1e-9)) + 1)
        before = scene.frame_current, scene.frame_subframe
        try:
            bone_rot, head = clip_export.sample_pose(scene, arm, bone_map, frames)
        finally:
            scene.frame_set(before[0], subframe=before[1])
        facing = clip_export.rig_facing(arm, builtin, props.FACINGS[player.rest_facing])
        body_rot = clip_export.body_rotations(arm, bone_map, facing, bone_rot)
        qpos = clip_export.qpos_from_pose(body_rot, head, handedness)
        contact = -1 if self.contact_frame < 0 else int(round((self.contact_frame - start) / step))
        action = arm.animation_data.action if arm.animation_data else None
        request = {
            "fps": float(self.fps),
            "skill": self.skill,
            "handedness": handedness,
            "height_m": round(float(height), 4),
            "joint_names": rig.joint_names(handedness),
            "contact_frame": contact,
            "recentre": self.recentre,
            "source": {
                "rig": arm.name,
                "action": action.name if action else None,
                "bone_map": "BUILTIN" if builtin else target.bone_map,
                "scene_frames": [float(frames[0]), float(frames[-1])],
                "scene_fps": scene_fps,
            },
        }
        return request, qpos


CLASSES = (
    TABLETENNIS_OT_add_camera,
    TABLETENNIS_OT_render,
    TABLETENNIS_OT_render_rally,
    TABLETENNIS_OT_frame_hit,
    TABLETENNIS_OT_export_usd,
    TABLETENNIS_OT_export_clip,
    TABLETENNIS_OT_export_action_clip,
)
