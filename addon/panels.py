"""Sidebar panels (3D View > N > Table Tennis): players, shots, simulate and bake, cameras and render."""

from __future__ import annotations

import bpy


class _Panel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Table Tennis"


class TABLETENNIS_PT_main(_Panel, bpy.types.Panel):
    bl_label = "Table Tennis"

    def draw(self, context):
        settings = context.scene.tabletennis
        layout = self.layout
        layout.operator("tabletennis.create_arena", icon="MESH_PLANE")
        col = layout.column(align=True)
        col.prop(settings, "mode")
        col.prop(settings, "points")
        col.prop(settings, "seed")
        col.prop(settings, "first_server")
        col.prop(settings, "rate_hz")
        layout.prop(settings, "recording_path")
        row = layout.row(align=True)
        row.operator("tabletennis.simulate", icon="PLAY")
        row.operator("tabletennis.bake", icon="KEYINGSET")
        layout.prop(settings, "bake_after_simulate")
        if 0.0 < settings.progress < 1.0:
            layout.progress(factor=settings.progress, text="Simulating… Esc cancels")
        if settings.status:
            layout.label(text=settings.status)


class TABLETENNIS_PT_players(_Panel, bpy.types.Panel):
    bl_label = "Players"
    bl_parent_id = "TABLETENNIS_PT_main"

    def draw(self, context):
        settings = context.scene.tabletennis
        for i, player in enumerate((settings.player_0, settings.player_1)):
            box = self.layout.box()
            box.label(text=f"Player {i} ({'-x' if i == 0 else '+x'} end)")
            box.prop(player, "kind")
            if player.kind == "humanoid":
                box.prop(player, "handedness")
                box.prop(player, "height_m")
                box.prop(player, "rig")
                if player.rig is not None:
                    box.prop(player, "bone_map")
                    if player.bone_map == "CUSTOM":
                        box.prop(player, "custom_map")
                    box.prop(player, "rest_facing")


class TABLETENNIS_PT_shots(_Panel, bpy.types.Panel):
    bl_label = "Directed Shots"
    bl_parent_id = "TABLETENNIS_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        settings = context.scene.tabletennis
        for i, shot in enumerate(settings.shots):
            row = self.layout.row(align=True)
            row.prop(shot, "player", text="")
            row.prop(shot, "skill", text="")
            row.prop(shot, "target", text="")
            row.operator("tabletennis.shot_remove", text="", icon="X").index = i
        self.layout.operator("tabletennis.shot_add", icon="ADD")


class TABLETENNIS_PT_bake(_Panel, bpy.types.Panel):
    bl_label = "Bake"
    bl_parent_id = "TABLETENNIS_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        settings = context.scene.tabletennis
        self.layout.prop(settings, "frame_start")
        self.layout.prop(settings, "set_frame_range")


class TABLETENNIS_PT_output(_Panel, bpy.types.Panel):
    bl_label = "Cameras and Output"
    bl_parent_id = "TABLETENNIS_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        settings = context.scene.tabletennis
        layout = self.layout
        row = layout.row(align=True)
        row.prop(settings, "camera_rig", text="")
        row.operator("tabletennis.add_camera", text="Add", icon="CAMERA_DATA")
        layout.prop(settings, "render_engine")
        if settings.render_engine == "CYCLES":
            layout.prop(settings, "render_samples")
        layout.prop(settings, "render_path")
        layout.prop(settings, "render_format")
        row = layout.row(align=True)
        row.operator("tabletennis.render", text="Render Frame", icon="RENDER_STILL").animation = False
        row.operator("tabletennis.render", text="Render Animation", icon="RENDER_ANIMATION").animation = True
        layout.operator("tabletennis.export_usd", icon="EXPORT")
        layout.operator("tabletennis.export_clip", icon="ARMATURE_DATA")


CLASSES = (
    TABLETENNIS_PT_main,
    TABLETENNIS_PT_players,
    TABLETENNIS_PT_shots,
    TABLETENNIS_PT_bake,
    TABLETENNIS_PT_output,
)
