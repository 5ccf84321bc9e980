"""Writing an Action: one slotted Action per bake, a slot per object, keyframes written in bulk.

Slotted Actions arrived in Blender 4.4. On 4.2 and 4.3 (no `Action.slots`) the same writer makes one
legacy Action per object instead (F-curves straight on the Action); everything else is the same.
"""

from __future__ import annotations

import bpy
import numpy as np

BAKE_TAG = "tts_bake"
_INTERPOLATION = {"CONSTANT": 0, "LINEAR": 1, "BEZIER": 2}
SLOTTED = bpy.app.version >= (4, 4, 0)  # slotted Actions; RNA properties are not class attributes


class ActionWriter:
    """Builds one Action (layer + keyframe strip) and binds objects to their own slots in it.

    Without slotted Actions (Blender < 4.4) each bound object gets an Action of its own.
    """

    def __init__(self, name: str, tag: str = BAKE_TAG) -> None:
        self.name, self.tag = name, tag
        self.actions: list[bpy.types.Action] = []
        self.n_keys = 0
        if SLOTTED:
            self.strip = self._new_action(name).layers.new("Bake").strips.new(type="KEYFRAME")

    def _new_action(self, name: str) -> bpy.types.Action:
        action = bpy.data.actions.new(name)
        action[self.tag] = True
        self.actions.append(action)
        return action

    @property
    def action(self) -> bpy.types.Action | None:
        """The bake's Action (slotted), or the first object's (legacy); None when nothing was keyed."""
        return self.actions[0] if self.actions else None

    def bind(self, obj: bpy.types.Object):
        """Give `obj` a slot in this Action and assign both; returns what holds its F-curves.

        That is the slot's channelbag, or (legacy) the object's own new Action.
        """
        anim = obj.animation_data or obj.animation_data_create()
        if not SLOTTED:
            anim.action = self._new_action(f"{self.name} {obj.name}")
            return anim.action
        slot = self.action.slots.new(id_type="OBJECT", name=obj.name)
        anim.action = self.action
        anim.action_slot = slot
        return self.strip.channelbag(slot, ensure=True)

    def discard_if_empty(self) -> None:
        """Remove the Action when no object was bound (only markers baked)."""
        if SLOTTED and not self.action.slots:
            bpy.data.actions.remove(self.actions.pop())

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
            if SLOTTED:
                fc = channelbag.fcurves.new(data_path, index=index, group_name=group or "")
            else:
                fc = channelbag.fcurves.new(data_path, index=index, action_group=group or "")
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
