"""Writing an Action: one slotted Action per bake, a slot per object, keyframes written in bulk.

Slotted Actions arrived in Blender 4.4. On 4.2 and 4.3 (no `Action.slots`) the same writer makes one
legacy Action per object instead (F-curves straight on the Action); everything else is the same.

The bake is non-destructive: each object plays it from an NLA track of its own, "TT Bake", one strip
per point, and its active Action (the layer the animator keys into, blended with Combine: edits add to
the bake) is never the bake's. A re-bake replaces the track and leaves the active Action alone.
"""

from __future__ import annotations

import math

import bpy
import numpy as np

BAKE_TAG = "tts_bake"
TRACK_NAME = "TT Bake"
_INTERPOLATION = {"CONSTANT": 0, "LINEAR": 1, "BEZIER": 2}
SLOTTED = bpy.app.version >= (4, 4, 0)  # slotted Actions; RNA properties are not class attributes


class ActionWriter:
    """Builds one Action (layer + keyframe strip) and binds objects to their own slots in it.

    Without slotted Actions (Blender < 4.4) each bound object gets an Action of its own.
    """

    def __init__(
        self, name: str, segments: list[tuple[float, float]] | None = None, tag: str = BAKE_TAG
    ) -> None:
        """`segments`: the frames (first, last) of each NLA strip, one per point, in order; None: the
        Action is assigned as the objects' active Action instead (the rally camera's)."""
        self.name, self.tag, self.segments = name, tag, segments
        self.actions: list[bpy.types.Action] = []
        self.bound: dict[str, tuple[bpy.types.Object, bpy.types.Action, object]] = {}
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
        """Give `obj` a slot in this Action (its earlier bake's track removed); returns what holds its
        F-curves: the slot's channelbag, or (legacy) the object's own new Action. `place` puts it on the
        object's NLA track."""
        anim = obj.animation_data or obj.animation_data_create()
        if self.segments is None:
            return self._assign(obj, anim)
        clear_bake(obj)
        if not SLOTTED:
            action = self._new_action(f"{self.name} {obj.name}")
            self.bound[obj.name] = (obj, action, None)
            return action
        slot = self.action.slots.new(id_type="OBJECT", name=obj.name)
        self.bound[obj.name] = (obj, self.action, slot)
        anim.action_blend_type = "COMBINE"
        return self.strip.channelbag(slot, ensure=True)

    def _assign(self, obj: bpy.types.Object, anim):
        if not SLOTTED:
            anim.action = self._new_action(f"{self.name} {obj.name}")
            return anim.action
        slot = self.action.slots.new(id_type="OBJECT", name=obj.name)
        anim.action = self.action
        anim.action_slot = slot
        return self.strip.channelbag(slot, ensure=True)

    def place(self, obj: bpy.types.Object) -> None:
        """Put the bound `obj`'s keys on its "TT Bake" NLA track, a strip per segment (again: nothing)."""
        obj, action, slot = self.bound[obj.name]
        anim = obj.animation_data
        if any(is_bake_track(t) for t in anim.nla_tracks):
            return
        anim.action_blend_type = "COMBINE"
        track = anim.nla_tracks.new()
        track.name = TRACK_NAME
        beyond = int(math.ceil(self.segments[-1][1])) + 2
        for k, (f0, f1) in enumerate(self.segments):
            # A new strip spans the whole Action and must fit in the track: added past the end, trimmed to
            # its point, then moved into place (frame_start_ui keeps its length).
            strip = track.strips.new(f"TT point {k + 1}", beyond, action)
            if slot is not None:
                strip.action_slot = slot
            # Each setter clamps against the other's current value (and the strip's place): set both twice.
            for _ in range(2):
                strip.action_frame_end = max(f1, f0 + 1e-2)
                strip.action_frame_start = f0
            strip.frame_start_ui = f0
            strip.extrapolation = "HOLD" if k == 0 else "HOLD_FORWARD"
            strip.blend_type = "REPLACE"
        track.lock = True  # the animator edits in the layer above, not the bake's strips

    def place_all(self) -> None:
        if self.segments is None:
            return
        for obj, _, _ in self.bound.values():
            self.place(obj)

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


def is_bake_track(track: bpy.types.NlaTrack) -> bool:
    """A track the add-on made: every strip plays a bake Action (track names need not be unique, so a user's
    own track called "TT Bake" is not)."""
    return len(track.strips) > 0 and all(
        s.action is not None and s.action.get(BAKE_TAG) for s in track.strips
    )


def bake_actions(obj: bpy.types.Object) -> list[bpy.types.Action]:
    """The add-on's bake Actions `obj` plays: on its "TT Bake" track (or, from a bake before the NLA
    tracks, as its active Action)."""
    anim = obj.animation_data
    if anim is None:
        return []
    out = [s.action for t in anim.nla_tracks if is_bake_track(t) for s in t.strips]
    if anim.action is not None and anim.action.get(BAKE_TAG):
        out.append(anim.action)
    return list(dict.fromkeys(out))


def clear_bake(obj: bpy.types.Object) -> None:
    """Take the add-on's bake off `obj` (its track; a bake Action left active by an older bake)."""
    anim = obj.animation_data
    if anim is None:
        return
    for track in [t for t in anim.nla_tracks if is_bake_track(t)]:
        anim.nla_tracks.remove(track)
    if anim.action is not None and anim.action.get(BAKE_TAG):
        anim.action = None


def previous_bake_actions(objects: list[bpy.types.Object]) -> set[bpy.types.Action]:
    """The add-on's bake Actions `objects` play now."""
    return {a for obj in objects for a in bake_actions(obj)}


def keep_user_action(obj: bpy.types.Object, first: bool) -> None:
    """The first time a bake goes onto a user's rig `obj`, set its own Action aside (a fake user keeps it;
    `release_rig` gives it back) so that it does not override the bake; on a re-bake (`first` False) the
    active Action is the animator's edits over the bake and stays."""
    anim = obj.animation_data
    if first and anim is not None and anim.action is not None and not anim.action.get(BAKE_TAG):
        anim.action.use_fake_user = True
        obj["tts_previous_action"] = anim.action.name
        anim.action = None


def remove_unused(actions: set[bpy.types.Action]) -> None:
    """Delete earlier bake Actions that nothing uses any more (the user's Actions are never passed here)."""
    for action in actions:
        if action.get(BAKE_TAG) and action.users == 0:
            bpy.data.actions.remove(action)
