"""Sidebar panels (3D View > N > Table Tennis): arena, match, players, shots, simulate and bake, render."""

from __future__ import annotations

import bpy

from . import live, props, shots


class _Panel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Table Tennis"


class TABLETENNIS_PT_main(_Panel, bpy.types.Panel):
    bl_label = "Table Tennis"

    def draw(self, context):
        settings = context.scene.tabletennis
        layout = self.layout
        row = layout.row(align=True)
        row.operator("tabletennis.create_arena", icon="MESH_PLANE")
        row.prop(settings, "use_addon_world", text="", icon="WORLD")
        if 0.0 < settings.progress < 1.0:
            layout.progress(factor=settings.progress, text="Simulating… Esc cancels")
        if settings.status:
            layout.label(text=settings.status)


class TABLETENNIS_PT_match(_Panel, bpy.types.Panel):
    bl_label = "Match"
    bl_parent_id = "TABLETENNIS_PT_main"

    def draw_header_preset(self, _context):
        row = self.layout.row(align=True)
        label = bpy.types.TABLETENNIS_MT_match_presets.bl_label
        row.menu("TABLETENNIS_MT_match_presets", text=label, icon="PRESET")
        row.operator("tabletennis.match_preset_add", text="", icon="ADD")
        row.operator("tabletennis.match_preset_add", text="", icon="REMOVE").remove_active = True

    def draw(self, context):
        settings = context.scene.tabletennis
        col = self.layout.column(align=True)
        col.prop(settings, "mode")
        col.prop(settings, "points")
        col.prop(settings, "seed")
        col.prop(settings, "first_server")
        col.prop(settings, "rate_hz")


class TABLETENNIS_PT_players(_Panel, bpy.types.Panel):
    bl_label = "Players"
    bl_parent_id = "TABLETENNIS_PT_main"

    def draw(self, context):
        settings = context.scene.tabletennis
        for i, player in enumerate((settings.player_0, settings.player_1)):
            box = self.layout.box()
            box.label(text=f"Player {i} ({'-x' if i == 0 else '+x'} end)")
            box.prop(player, "kind")
            if player.kind == "person":
                box.prop(player, "person_object")
                continue  # a person plays as the object moves: no strategy, no body
            if player.kind == "live":
                box.label(text="You play this side: Play Live (Simulate & Bake)", icon="HAND")
                box.prop(player, "handedness")  # the hand whose VR controller plays, where VR runs
                continue
            box.label(text="Strategy")
            row = box.row(align=True)
            for key in props.AVAILABLE_STRATEGIES:
                row.prop_enum(player, "strategy", key)
            missing = [key for key, *_ in props.STRATEGIES if key not in props.AVAILABLE_STRATEGIES]
            if missing:
                row = box.row(align=True)
                row.enabled = False  # a learned strategy whose bundle is not installed
                for key in missing:
                    row.prop_enum(player, "strategy", key)
            if player.strategy not in props.AVAILABLE_STRATEGIES:
                box.label(text="Not installed: this strategy's bundle is missing", icon="ERROR")
            if player.strategy in props.LEARNED_STRATEGIES:
                col = box.column(align=True)
                col.label(text="Style")
                col.prop(player, "temperature")
                col.prop(player, "target_spread")
                col.prop(player, "aggressiveness")
                col.prop(player, "skill_weights")
            if player.kind == "floating":
                col = box.column(align=True)
                col.prop(player, "limits")
                col.prop(player, "normal_noise_rad")
                col.prop(player, "speed_noise")
            else:
                box.prop(player, "handedness")
                box.prop(player, "height_m")
                box.prop(player, "controller")
                if player.controller == "FILE":
                    box.prop(player, "controller_path")
                box.prop(player, "rig")
                if player.rig is not None:
                    box.operator("tabletennis.height_from_rig").player = i
                    box.prop(player, "bone_map")
                    if player.bone_map == "CUSTOM":
                        box.prop(player, "custom_map")
                    box.prop(player, "rest_facing")
                    box.prop(player, "fit_rig")


class TABLETENNIS_UL_shots(bpy.types.UIList):
    """The shot list: who plays, which stroke, and the target empty's x, y (editable here or by dragging)"""

    def draw_item(self, context, layout, _data, shot, _icon, _active, _prop, index=0):
        row = layout.row(align=True)
        problem = shots.shot_problem(shot)
        row.alert = problem is not None
        row.label(text=f"{index + 1}", icon="ERROR" if problem else "DOT")
        row.prop(shot, "player", text="")
        row.prop(shot, "skill", text="")
        if shot.result_status:
            row.label(text="", icon=shots.RESULT_ICONS.get(shot.result_status, "DOT"))
        if shots.target_in_scene(context.scene, shot):
            row.prop(shot.target_object, "location", index=0, text="x")
            row.prop(shot.target_object, "location", index=1, text="y")
        else:
            row.operator(
                "tabletennis.shot_place_target", text="Place target", icon="EMPTY_AXIS"
            ).index = index


class TABLETENNIS_PT_shots(_Panel, bpy.types.Panel):
    bl_label = "Shots"
    bl_parent_id = "TABLETENNIS_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        settings = context.scene.tabletennis
        layout = self.layout
        row = layout.row()
        row.template_list("TABLETENNIS_UL_shots", "", settings, "shots", settings, "active_shot", rows=3)
        col = row.column(align=True)
        col.operator("tabletennis.shot_add", text="", icon="ADD")
        col.operator("tabletennis.shot_remove", text="", icon="REMOVE").index = settings.active_shot
        for line in shots.problems(settings):
            box = layout.box()
            box.alert = True
            box.label(text=line, icon="ERROR")
        if settings.shots and 0 <= settings.active_shot < len(settings.shots):
            active = settings.shots[settings.active_shot]
            row = layout.row(align=True)
            row.prop(active, "speed")
            row.prop(active, "arc_m")
            row = layout.row(align=True)
            row.prop(active, "spin")
            row.prop(active, "hit")
        if settings.shots:
            layout.label(text="Drag the target empties on the table; Simulate reads where they are.")
        played = [(i, s) for i, s in enumerate(settings.shots) if s.result]
        if played:
            box = layout.box()
            box.label(text="The last Simulate:")
            col = box.column(align=True)
            for i, shot in played:
                col.label(
                    text=f"{i + 1}. {shot.result}", icon=shots.RESULT_ICONS.get(shot.result_status, "DOT")
                )
        box = layout.box()
        box.label(text="Serve")
        box.prop(settings, "toss_height_m")
        box.row().prop(settings, "serve_target", expand=True)
        if settings.serve_target == "FIXED":
            col = box.column(align=True)
            col.prop(settings, "serve_depth_m")
            col.prop(settings, "serve_y_m")


class TABLETENNIS_PT_bake(_Panel, bpy.types.Panel):
    bl_label = "Simulate & Bake"
    bl_parent_id = "TABLETENNIS_PT_main"

    def draw(self, context):
        settings = context.scene.tabletennis
        layout = self.layout
        layout.prop(settings, "recording_path")
        row = layout.row(align=True)
        row.operator("tabletennis.simulate", icon="PLAY")
        row.operator("tabletennis.bake", icon="KEYINGSET")
        if live.live_side(settings) is not None:
            layout.operator("tabletennis.play_live", icon="HAND")
        layout.prop(settings, "bake_after_simulate")
        col = layout.column(align=True)
        col.prop(settings, "frame_start")
        col.prop(settings, "frame_rate")
        col.prop(settings, "set_frame_range")
        layout.label(text="Bake")
        grid = layout.grid_flow(columns=3, align=True)
        for part in ("players", "paddles", "ball", "markers", "score", "arena"):
            grid.prop(settings, f"bake_{part}", toggle=True)
        layout.prop(settings, "between_points")
        row = layout.row(align=True)
        row.prop(settings, "ball_scale")
        row.prop(settings, "ball_trail", toggle=True)


class TABLETENNIS_PT_output(_Panel, bpy.types.Panel):
    bl_label = "Render"
    bl_parent_id = "TABLETENNIS_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        settings = context.scene.tabletennis
        layout = self.layout
        row = layout.row(align=True)
        row.prop(settings, "camera_rig", text="")
        row.operator("tabletennis.add_camera", text="Add", icon="CAMERA_DATA")
        if settings.camera_rig == "FRAME_PLAYER":
            layout.prop(settings, "camera_player")
        layout.prop(settings, "render_engine")
        if settings.render_engine == "CYCLES":
            layout.prop(settings, "render_samples")
        layout.prop(settings, "render_path")
        layout.prop(settings, "render_format")
        row = layout.row(align=True)
        row.operator("tabletennis.render", text="Render Frame", icon="RENDER_STILL").animation = False
        row.operator("tabletennis.render", text="Render Animation", icon="RENDER_ANIMATION").animation = True
        row = layout.row(align=True)
        row.prop(settings, "render_rally")
        row.operator("tabletennis.render_rally", icon="RENDER_ANIMATION").rally = settings.render_rally
        row = layout.row(align=True)
        row.prop(settings, "frame_hit")
        row.operator("tabletennis.frame_hit", icon="VIEW_CAMERA").hit_index = settings.frame_hit
        layout.operator("tabletennis.export_usd", icon="EXPORT")
        layout.operator("tabletennis.export_clip", icon="ARMATURE_DATA")
        layout.operator("tabletennis.export_action_clip", icon="ACTION")


CLASSES = (
    TABLETENNIS_UL_shots,
    TABLETENNIS_PT_main,
    TABLETENNIS_PT_match,
    TABLETENNIS_PT_players,
    TABLETENNIS_PT_shots,
    TABLETENNIS_PT_bake,
    TABLETENNIS_PT_output,
)
