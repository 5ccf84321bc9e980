"""Writing an Action: one slotted Action per bake, a slot per object, keyframes written in bulk."""

from __future__ import annotations

import bpy
import numpy as np

BAKE_TAG = "tts_bake"
_INTERPOLATION = {"CONSTANT": 0, "LINEAR": 1, "BEZIER": 2}


class ActionWriter:
    """Builds one Action (layer + keyframe strip) and binds objects to their own slots in it."""

    def __init__(self, name: str, tag: str = BAKE_TAG) -> None:
        self.action = bpy.data.actions.new(name)
        self.action[tag] = True
        self.strip = self.action.layers.new("Bake").strips.new(type="KEYFRAME")
        self.n_keys = 0

    def bind(self, obj: bpy.types.Object):
        """Give `obj` a slot in this Action and assign both; returns the slot's channelbag."""
        slot = self.action.slots.new(id_type="OBJECT", name=obj.name)
        anim = obj.animation_data or obj.animation_data_create()
        anim.action = self.action
        anim.action_slot = slot
        return self.strip.channelbag(slot, ensure=True)

    def curves(
        self,
        channelbag,
        data_path: str,
        frames: np.ndarray,
        values: np.ndarray,
        interpolation: str = "LINEAR",
        group: str | None = None,
    ) -> None:
        """One F-curve per column of `values` (N, C) at `frames` (N,), written with foreach_set."""
        values = np.asarray(values, dtype=np.float64).reshape(len(frames), -1)
        n = len(frames)
        co = np.empty((n, 2), dtype=np.float32)
        co[:, 0] = frames
        interp = np.full(n, _INTERPOLATION[interpolation], dtype=np.int32)
        for index in range(values.shape[1]):
            fc = channelbag.fcurves.new(data_path, index=index, group_name=group or "")
            points = fc.keyframe_points
            points.add(n)
            co[:, 1] = values[:, index]
            points.foreach_set("co", co.ravel())
            points.foreach_set("interpolation", interp)
            fc.update()
            self.n_keys += n


def previous_bake_actions(objects: list[bpy.types.Object]) -> set[bpy.types.Action]:
    """The add-on's bake Actions currently assigned to `objects`."""
    out = set()
    for obj in objects:
        anim = obj.animation_data
        if anim is not None and anim.action is not None and anim.action.get(BAKE_TAG):
            out.add(anim.action)
    return out


def keep_user_action(obj: bpy.types.Object) -> None:
    """Before a bake replaces a user's own Action on `obj`, protect it with a fake user and remember it."""
    anim = obj.animation_data
    if anim is not None and anim.action is not None and not anim.action.get(BAKE_TAG):
        anim.action.use_fake_user = True
        obj["tts_previous_action"] = anim.action.name


def remove_unused(actions: set[bpy.types.Action]) -> None:
    """Delete earlier bake Actions that nothing uses any more (the user's Actions are never passed here)."""
    for action in actions:
        if action.get(BAKE_TAG) and action.users == 0:
            bpy.data.actions.remove(action)
