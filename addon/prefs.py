"""Add-on preferences: where simulations run."""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty

# The extension's package (this module is `<package>.addon.prefs`).
PACKAGE = __package__.rsplit(".", 1)[0]


class TTS_Preferences(bpy.types.AddonPreferences):
    bl_idname = PACKAGE

    background_in_process: BoolProperty(
        name="In -b, simulate in Blender's process",
        description=(
            "Without a window (blender -b) simulations run synchronously; on: inside Blender's own Python, "
            "off: in a child process, waited for. With a window they always run in a child process, so the "
            "interface stays responsive and MuJoCo is never imported into Blender (it fails there on some "
            "Windows builds)"
        ),
        default=True,
    )

    def draw(self, context: bpy.types.Context) -> None:
        self.layout.prop(self, "background_in_process")


def preferences(context: bpy.types.Context) -> TTS_Preferences | None:
    addon = context.preferences.addons.get(PACKAGE)
    return addon.preferences if addon is not None else None


CLASSES = (TTS_Preferences,)
