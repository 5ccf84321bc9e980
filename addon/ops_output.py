"""Output operators: camera rigs, rendering, USD export (Blender's exporter) and skill clips."""

from __future__ import annotations

import json
from pathlib import Path

import bpy
import numpy as np

from . import cameras, clip_export, clip_writer, prefs, props, rig, scene_parts, worker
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
        if cameras.RIGS[settings.camera_rig][2] == "rally":
            path = recording_path(settings)
            if not path.exists():
                self.report({"ERROR"}, f"The rally camera follows a recording: {path} does not exist yet")
                return {"CANCELLED"}
            try:
                rec = load_recording(path)
            except (OSError, ValueError) as e:
                self.report({"ERROR"}, str(e))
                return {"CANCELLED"}
        cameras.add_camera_rig(context.scene, settings.camera_rig, rec, settings.frame_start)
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
            cameras.add_camera_rig(scene, settings.camera_rig)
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


def skill_clip(rec, hit_index: int) -> dict[str, np.ndarray]:
    """Arrays of a skill clip (docs/motions.md's fields) around the `hit_index`-th hit of a humanoid."""
    hits = [e for e in rec.events if e["kind"] == "hit"]
    if not 0 <= hit_index < len(hits):
        raise ValueError(f"hit {hit_index}: the recording has {len(hits)} hits")
    hit = hits[hit_index]
    player = hit["player"]
    info = rec.meta["players"][player]
    if info["kind"] != "humanoid":
        raise ValueError(f"hit {hit_index} was played by a {info['kind']} player: only humanoids make clips")
    before, after = CLIP_WINDOW_S
    keep = (rec.time >= hit["t"] - before) & (rec.time <= hit["t"] + after)
    frames = np.flatnonzero(keep)
    contact = int(np.argmin(np.abs(rec.time[frames] - hit["t"])))
    meta = {
        "source": "Table Tennis Sim add-on: clip cut from a recording",
        "hit": hit,
        "handedness": info["handedness"],
        "joint_names": info["joint_names"],
        "body_names": info["body_names"],
        "recording_meta": {k: rec.meta[k] for k in ("seed", "settings", "versions", "created_utc")},
    }
    return {
        "fps": np.float64(rec.meta["rate_hz"]),
        "qpos": rec.qpos[player][frames],
        "body_pos": rec.body_pos[player, frames],
        "paddle_pos": rec.paddle_pos[player, frames],
        "paddle_vel": rec.paddle_vel[player, frames],
        "skill": np.str_(hit.get("skill") or ""),
        "contact_frame": np.int64(contact),
        "meta": np.str_(json.dumps(meta)),
    }


class TABLETENNIS_OT_export_clip(bpy.types.Operator):
    """Write a humanoid's stroke around one hit as a motion clip (.npz) for the training library"""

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
        from sim_backend.atomic import atomic_write

        try:
            clip = skill_clip(load_recording(recording_path(context.scene.tabletennis)), self.hit_index)
        except (OSError, ValueError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        path = Path(bpy.path.abspath(self.filepath))
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(path, suffix=".npz") as tmp, open(tmp, "wb") as f:
            np.savez(f, **clip)
        context.scene.tabletennis.status = f"Wrote clip {path}"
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
        try:
            request, qpos = self._sample(context)
            path = Path(bpy.path.abspath(self.filepath))
            request["name"] = path.stem
            preferences = prefs.preferences(context)
            ensure_sim_backend()
            if bpy.app.background and (preferences is None or preferences.background_in_process):
                notes = clip_writer.write_clip(request, qpos, path)
            else:
                notes = clip_writer.write_clip_in_child(request, qpos, path, worker.child_environment())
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
    TABLETENNIS_OT_export_usd,
    TABLETENNIS_OT_export_clip,
    TABLETENNIS_OT_export_action_clip,
)
