"""Operators: build the arena, simulate (without freezing the UI; Esc cancels), bake, edit the shot list."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import bpy

from . import bake, cameras, glide_back, person, prefs, props, rig, scene_parts, shots, worker
from .backend import ensure_sim_backend, load_recording


def recording_path(settings: props.TTS_Settings) -> Path:
    """The recording's absolute path ('//' is the .blend's folder, or the temp folder when unsaved)."""
    raw = settings.recording_path or "//table_tennis.npz"
    if raw.startswith("//") and not bpy.data.filepath:
        return Path(tempfile.gettempdir()) / raw[2:]
    return Path(bpy.path.abspath(raw))


def character_targets(settings: props.TTS_Settings) -> dict[int, bake.CharacterTarget]:
    """The user rigs chosen in the panel, by player (players without one get the built-in rig)."""
    out = {}
    for i, player in enumerate((settings.player_0, settings.player_1)):
        if player.rig is None:
            continue
        custom = None
        if player.bone_map == "CUSTOM":
            if player.custom_map is None:
                raise ValueError(f"player {i}: the custom bone map needs a text block")
            try:
                custom = json.loads(player.custom_map.as_string())
            except json.JSONDecodeError as e:
                raise ValueError(
                    f"player {i}: bone map text {player.custom_map.name!r} is not JSON: {e}"
                ) from None
        out[i] = bake.CharacterTarget(
            player.rig, player.bone_map, custom, props.FACINGS[player.rest_facing], player.fit_rig
        )
    return out


def bake_file(context: bpy.types.Context, path: Path) -> bake.BakeResult:
    settings = context.scene.tabletennis
    rec = load_recording(path)
    if settings.between_points == "GLIDE":
        rec = glide_back.glide_back(rec)
    parts = tuple(p for p in bake.PARTS if getattr(settings, f"bake_{p}"))
    if not parts:
        raise ValueError("nothing to bake: tick at least one of players, paddles, ball, markers, score")
    result = bake.bake(
        context.scene,
        rec,
        frame_start=settings.frame_start,
        characters=character_targets(settings) if "players" in parts else {},
        set_frame_range=settings.set_frame_range,
        parts=parts,
        fps=None if settings.frame_rate == "SCENE" else float(settings.frame_rate),
        ball_scale=settings.ball_scale,
        ball_trail=settings.ball_trail,
    )
    cameras.update_rally_camera(context.scene, rec, settings.frame_start)
    if cameras.FOCUS_PROP in context.scene:  # a new bake frames whole points again
        del context.scene[cameras.FOCUS_PROP]
    cameras.update_framing(context.scene, rec, settings.frame_start, settings.between_points == "CUT")
    return result


def simulate_problems(settings: props.TTS_Settings, live: bool = False) -> list[str]:
    """What stops a simulation before it starts: a setting that is not a number, unplayable shot targets,
    strategies not shipped yet, a Person (live) player outside Play Live (`live`)."""
    out = props.non_finite(settings, "Simulation settings")
    if not live:
        out += [
            f"player {i} is a Person (live): play it with Play Live in the 3D viewport"
            for i, p in enumerate((settings.player_0, settings.player_1))
            if p.kind == "live"
        ]
    for i, player in enumerate((settings.player_0, settings.player_1)):
        out += props.non_finite(player, f"player {i}")
    for i, shot in enumerate(settings.shots):
        out += props.non_finite(shot, f"Shot {i + 1}")
    out += shots.problems(settings)
    for i, player in enumerate((settings.player_0, settings.player_1)):
        if player.strategy not in props.AVAILABLE_STRATEGIES:
            problem = (
                props.strategy_problem(player.strategy) or f"the {player.strategy} strategy is not installed"
            )
            out.append(f"player {i}: {problem}")
        try:
            props.player_controller(i, player)
        except ValueError as e:
            out.append(str(e))
    return out


class TABLETENNIS_OT_create_arena(bpy.types.Operator):
    """Add the floor, the table and the net (replacing an arena made earlier), a sun, a lit world where the scene has none, and a camera where it has none"""

    bl_idname = "tabletennis.create_arena"
    bl_label = "Create Arena"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        scene_parts.build_arena(context.scene)
        settings = context.scene.tabletennis
        cameras.add_light(context.scene)
        cameras.add_world(context.scene, replace=settings.use_addon_world)
        if context.scene.camera is None:
            cameras.add_camera_rig(context.scene, settings.camera_rig, player=settings.camera_player)
        self.report({"INFO"}, "Arena created")
        return {"FINISHED"}


class TABLETENNIS_OT_bake(bpy.types.Operator):
    """Bake the recording onto the ball, paddles and characters (replaces only an earlier bake)"""

    bl_idname = "tabletennis.bake"
    bl_label = "Bake Recording"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        settings = context.scene.tabletennis
        path = recording_path(settings)
        try:
            result = bake_file(context, path)
        except (OSError, ValueError) as e:
            settings.status = f"Bake failed: {e}"
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        restored = scene_parts.restore_arena(context.scene) if settings.bake_arena else []
        if restored:  # the arena made again: its light and (where the scene has none) its world too
            if scene_parts.find(context.scene, "light_sun") is None:
                cameras.add_light(context.scene)
            cameras.add_world(context.scene)
            result.warnings.append(
                f"added the arena's {', '.join(restored)}, missing from the scene (untick Bake > Arena to bake "
                "without)"
            )
        elif scene_parts.find(context.scene, "arena_table") is None:
            result.warnings.append(
                "the scene has no table (the add-on's arena; Bake > Arena is off): Create Arena adds table, "
                "net and floor"
            )
        settings.status = f"Baked {result.n_keys} keys, frames {result.frame_start}-{result.frame_end} in {result.seconds:.2f} s"
        if result.warnings:
            settings.status += "; " + "; ".join(result.warnings)
        self.report({"WARNING"} if result.warnings else {"INFO"}, settings.status)
        return {"FINISHED"}


class TABLETENNIS_OT_height_from_rig(bpy.types.Operator):
    """Set the simulated player's height to the chosen rig's (so that its hands meet the ball the simulated hands hit); simulate again after it"""

    bl_idname = "tabletennis.height_from_rig"
    bl_label = "Height from Rig"
    bl_options = {"REGISTER", "UNDO"}

    player: bpy.props.IntProperty(name="Player", description="Which player", default=0, min=0, max=1)

    def execute(self, context):
        player = (context.scene.tabletennis.player_0, context.scene.tabletennis.player_1)[self.player]
        if player.rig is None:
            self.report({"WARNING"}, f"Player {self.player} has no rig")
            return {"CANCELLED"}
        height = rig.rig_height(player.rig)
        lo, hi = props.HEIGHT_RANGE_M
        if not lo <= height <= hi:
            self.report(
                {"ERROR"},
                f"{player.rig.name!r} is {height:.2f} m tall: the simulated player can be {lo}-{hi} m",
            )
            return {"CANCELLED"}
        player.height_m = height
        self.report({"INFO"}, f"Player {self.player}: {height:.3f} m, the height of {player.rig.name!r}")
        return {"FINISHED"}


class TABLETENNIS_OT_simulate(bpy.types.Operator):
    """Simulate the match in a separate process (Esc cancels), write the recording and bake it"""

    bl_idname = "tabletennis.simulate"
    bl_label = "Simulate"
    bl_options = {"REGISTER"}

    _job: worker.SimulationJob | None = None
    _timer = None

    def _finish(self, context, path: Path) -> None:
        settings = context.scene.tabletennis
        settings.progress = 1.0
        settings.status = f"Simulated: {path.name}"
        if settings.shots:
            try:
                planned, sent = shots.record_results(settings, load_recording(path).events)
            except Exception as e:  # the recording is there; only the shot list's report is missing
                settings.status += f"; the shots' results could not be read: {e}"
            else:
                settings.status += f"; {planned} of {sent} listed shots played as planned (Shots panel)"
        if settings.bake_after_simulate:
            bpy.ops.tabletennis.bake()

    def execute(self, context):
        settings = context.scene.tabletennis
        refused = simulate_problems(settings)
        if refused:
            settings.status = "Cannot simulate: " + "; ".join(refused)
            self.report({"ERROR"}, settings.status)
            return {"CANCELLED"}
        shots.sync_targets(settings)
        shots.clear_results(settings)
        request = props.settings_request(settings)
        out = recording_path(settings)
        refused = person.write_person_poses(context.scene, settings, request, out)
        if refused:
            settings.status = "Cannot simulate: " + "; ".join(refused)
            self.report({"ERROR"}, settings.status)
            return {"CANCELLED"}
        # Settings are validated by sim_backend where it runs (MuJoCo is never imported into the GUI).
        ensure_sim_backend()
        if bpy.app.background:
            # No timers or modal handlers under -b: simulate synchronously.
            preferences = prefs.preferences(context)
            try:
                if preferences is None or preferences.background_in_process:
                    worker.simulate_to_file(request, out)
                else:
                    job = worker.SimulationJob(request, out)
                    job.start()
                    job.wait()
                    if job.error:
                        raise RuntimeError(job.error)
            except Exception as e:  # shown to the user; the recording is written atomically
                settings.status = f"Simulation failed: {e}"
                self.report({"ERROR"}, settings.status)
                return {"CANCELLED"}
            self._finish(context, out)
            return {"FINISHED"}
        self._job = worker.SimulationJob(request, out)
        self._job.start()
        settings.progress, settings.status = 0.0, "Simulating… (Esc cancels)"
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.2, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, 100)
        return {"RUNNING_MODAL"}

    def _end(self, context) -> None:
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)
        for area in context.screen.areas if context.screen else ():
            area.tag_redraw()

    def modal(self, context, event):
        settings = context.scene.tabletennis
        if event.type == "ESC":
            self._job.cancel()
            self._end(context)
            settings.status = "Simulation cancelled"
            self.report({"WARNING"}, settings.status)
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        done = self._job.poll()
        settings.progress = self._job.fraction
        context.window_manager.progress_update(int(self._job.fraction * 100))
        context.workspace.status_text_set(
            f"Table Tennis: simulating {self._job.text} ({self._job.fraction:.0%}), Esc cancels"
        )
        for area in context.screen.areas if context.screen else ():
            if area.type == "VIEW_3D":
                area.tag_redraw()
        if not done:
            return {"PASS_THROUGH"}
        self._end(context)
        if self._job.error:
            settings.status = f"Simulation failed: {self._job.error}"
            self.report({"ERROR"}, settings.status)
            return {"CANCELLED"}
        self._finish(context, self._job.result)
        return {"FINISHED"}


class TABLETENNIS_OT_shot_add(bpy.types.Operator):
    """Add a directed shot to the end of the list, with a target empty on the table to drag"""

    bl_idname = "tabletennis.shot_add"
    bl_label = "Add Shot"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        settings = context.scene.tabletennis
        shot = settings.shots.add()
        previous = settings.shots[-2].player if len(settings.shots) > 1 else "1"
        shot.player = {"0": "1", "1": "0"}.get(previous, "ANY")  # alternate sides as a rally does
        shot.target = shots.default_target(shot.player)
        shots.add_target(context.scene, shot)
        settings.active_shot = len(settings.shots) - 1
        return {"FINISHED"}


class TABLETENNIS_OT_shot_remove(bpy.types.Operator):
    """Remove a directed shot and the target empty the add-on made for it"""

    bl_idname = "tabletennis.shot_remove"
    bl_label = "Remove Shot"
    bl_options = {"REGISTER", "UNDO"}

    index: bpy.props.IntProperty(name="Index", description="Which shot to remove", default=0, min=0)

    def execute(self, context):
        settings = context.scene.tabletennis
        if self.index >= len(settings.shots):
            self.report({"WARNING"}, f"No shot {self.index + 1} to remove")
            return {"CANCELLED"}
        target = settings.shots[self.index].target_object
        settings.shots.remove(self.index)
        used = any(s.target_object == target for s in settings.shots)
        if target is not None and target.get(scene_parts.ROLE) == shots.TARGET_ROLE and not used:
            bpy.data.objects.remove(target)
        settings.active_shot = min(settings.active_shot, max(len(settings.shots) - 1, 0))
        return {"FINISHED"}


class TABLETENNIS_OT_shot_place_target(bpy.types.Operator):
    """Make a target empty for a shot whose empty is missing (at the shot's last known target)"""

    bl_idname = "tabletennis.shot_place_target"
    bl_label = "Place Target"
    bl_options = {"REGISTER", "UNDO"}

    index: bpy.props.IntProperty(name="Index", description="Which shot gets a target empty", default=0, min=0)

    def execute(self, context):
        settings = context.scene.tabletennis
        if self.index >= len(settings.shots):
            self.report({"WARNING"}, f"No shot {self.index + 1}")
            return {"CANCELLED"}
        shot = settings.shots[self.index]
        if shots.target_in_scene(context.scene, shot):
            self.report({"INFO"}, f"Shot {self.index + 1} already has its target {shot.target_object.name!r}")
            return {"CANCELLED"}
        shots.add_target(context.scene, shot)
        return {"FINISHED"}


CLASSES = (
    TABLETENNIS_OT_create_arena,
    TABLETENNIS_OT_simulate,
    TABLETENNIS_OT_bake,
    TABLETENNIS_OT_height_from_rig,
    TABLETENNIS_OT_shot_add,
    TABLETENNIS_OT_shot_remove,
    TABLETENNIS_OT_shot_place_target,
)
