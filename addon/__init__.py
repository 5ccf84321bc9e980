"""The Blender layer: properties, operators, panels, preferences, scene/rig building and baking.

It reaches the backend through `sim_backend.match.loop.simulate` (in a worker process, see worker.py)
and reads recordings with `sim_backend.io.recording.load_recording` (numpy only).
"""

from __future__ import annotations

import bpy

from . import live, ops, ops_output, panels, prefs, presets, props
from .backend import release_sim_backend

CLASSES = (
    *props.CLASSES,
    *prefs.CLASSES,
    *ops.CLASSES,
    *ops_output.CLASSES,
    *live.CLASSES,
    *presets.CLASSES,
    *panels.CLASSES,
)


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    props.register_properties()
    presets.register_paths()


def unregister() -> None:
    presets.unregister_paths()
    props.unregister_properties()
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
    release_sim_backend()
