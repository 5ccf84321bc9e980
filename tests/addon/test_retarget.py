"""Baking onto a user's rig through a bone map: a T-posed, Mixamo-named rig with other proportions.

The expected numbers are hand computations from the recording and the rig's bone table: fitted (the
default), the hips over the recorded pelvis at the height that stands the rig's longer legs on the
floor, the wrists on the body's wrists and the ankles on the body's ankles at the rig's own ankle
height; not fitted, each mapped limb bone along its body segment and the hips on the recorded pelvis.
"""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np
import pytest

from tests.addon.helpers import load

# A T-pose facing -y (its left hand toward +x), Mixamo names; clavicles and extra spine bones unmapped.
_BONES = {
    "Hips": (None, (0, 0, 1.0), (0, 0, 1.1)),
    "Spine": ("Hips", (0, 0, 1.1), (0, 0, 1.25)),
    "Spine1": ("Spine", (0, 0, 1.25), (0, 0, 1.38)),
    "Spine2": ("Spine1", (0, 0, 1.38), (0, 0, 1.5)),
    "Neck": ("Spine2", (0, 0, 1.5), (0, 0, 1.6)),
    "Head": ("Neck", (0, 0, 1.6), (0, 0, 1.8)),
    "RightShoulder": ("Spine2", (-0.04, 0, 1.46), (-0.17, 0, 1.46)),
    "RightArm": ("RightShoulder", (-0.17, 0, 1.46), (-0.45, 0, 1.46)),
    "RightForeArm": ("RightArm", (-0.45, 0, 1.46), (-0.71, 0, 1.46)),
    "RightHand": ("RightForeArm", (-0.71, 0, 1.46), (-0.8, 0, 1.46)),
    "LeftShoulder": ("Spine2", (0.04, 0, 1.46), (0.17, 0, 1.46)),
    "LeftArm": ("LeftShoulder", (0.17, 0, 1.46), (0.45, 0, 1.46)),
    "LeftForeArm": ("LeftArm", (0.45, 0, 1.46), (0.71, 0, 1.46)),
    "LeftHand": ("LeftForeArm", (0.71, 0, 1.46), (0.8, 0, 1.46)),
    "RightUpLeg": ("Hips", (-0.1, 0, 0.98), (-0.1, 0, 0.54)),
    "RightLeg": ("RightUpLeg", (-0.1, 0, 0.54), (-0.1, 0, 0.1)),
    "RightFoot": ("RightLeg", (-0.1, 0, 0.1), (-0.1, -0.15, 0.02)),
    "LeftUpLeg": ("Hips", (0.1, 0, 0.98), (0.1, 0, 0.54)),
    "LeftLeg": ("LeftUpLeg", (0.1, 0, 0.54), (0.1, 0, 0.1)),
    "LeftFoot": ("LeftLeg", (0.1, 0, 0.1), (0.1, -0.15, 0.02)),
}


_SEGMENTS = {  # mapped bone -> (body, child body) whose recorded positions give its direction
    "mixamorig:RightArm": ("right_upper_arm", "right_lower_arm"),
    "mixamorig:RightForeArm": ("right_lower_arm", "right_hand"),
    "mixamorig:LeftArm": ("left_upper_arm", "left_lower_arm"),
    "mixamorig:LeftForeArm": ("left_lower_arm", "left_hand"),
    "mixamorig:RightUpLeg": ("right_thigh", "right_shin"),
    "mixamorig:RightLeg": ("right_shin", "right_foot"),
    "mixamorig:LeftUpLeg": ("left_thigh", "left_shin"),
    "mixamorig:LeftLeg": ("left_shin", "left_foot"),
}


# The same skeleton named as MPFB's game-engine rig does.
MPFB_NAMES = {
    "Hips": "pelvis",
    "Spine": "spine_01",
    "Spine1": "spine_02",
    "Spine2": "spine_03",
    "Neck": "neck_01",
    "Head": "head",
    **{
        f"{side}{part}": f"{mpfb}_{side[0].lower()}"
        for side in ("Right", "Left")
        for part, mpfb in (
            ("Shoulder", "clavicle"),
            ("Arm", "upperarm"),
            ("ForeArm", "lowerarm"),
            ("Hand", "hand"),
            ("UpLeg", "thigh"),
            ("Leg", "calf"),
            ("Foot", "foot"),
        )
    },
}


def bone_name(name: str, naming: str) -> str:
    return MPFB_NAMES[name] if naming == "MPFB" else f"mixamorig:{name}"


def user_rig(scene, naming: str = "MIXAMO") -> bpy.types.Object:
    arm = bpy.data.objects.new("User Rig", bpy.data.armatures.new("User Rig"))
    scene.collection.objects.link(arm)
    arm.location = (0.5, 2.0, 0.0)  # the object's own transform must be compensated
    arm.scale = (1.2, 1.2, 1.2)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    for name, (parent, head, tail) in _BONES.items():
        eb = arm.data.edit_bones.new(bone_name(name, naming))
        eb.head, eb.tail = head, tail
        if parent:
            eb.parent = arm.data.edit_bones[bone_name(parent, naming)]
            eb.use_connect = False
    bpy.ops.object.mode_set(mode="OBJECT")
    return arm


def _bake_user_rig(scene, recording: Path, naming: str, fit: bool) -> bpy.types.Object:
    arm = user_rig(scene, naming)
    s = scene.tabletennis
    s.player_0.rig = arm
    s.player_0.bone_map = naming
    s.player_0.rest_facing = "-Y"
    s.player_0.fit_rig = fit
    s.recording_path = str(recording)
    assert bpy.ops.tabletennis.bake() == {"FINISHED"}, s.status
    return arm


@pytest.mark.parametrize("naming", ["MIXAMO", "MPFB"])
def test_user_rig_stands_on_the_floor_and_reaches_the_bodys_wrists_and_ankles(
    scene, humanoid_recording: Path, naming
) -> None:
    """The trunk and neck point along the body's; the rig (1.2 x this table's bones, legs 1.06 m against
    the body's ~0.85) stands on the floor: the hips over the pelvis at the height that puts its ankles
    where its rest pose has them, its wrists on the body's wrists, its ankles on the body's ankles at its
    own ankle height, each limb at its own bone lengths."""
    rec = load(humanoid_recording)
    arm = _bake_user_rig(scene, humanoid_recording, naming, fit=True)
    # No built-in body for a player baked onto a user rig.
    assert not any(o.type == "ARMATURE" and o != arm for o in scene.objects)
    names = rec.meta["players"][0]["body_names"]
    pos = rec.body_pos[0]

    def at(body: str, k: int) -> np.ndarray:
        return pos[k, names.index(body)]

    # By hand from the table above and the recording: leg lengths, the rig's rest ankle height.
    leg_sim = np.mean([np.linalg.norm(at(f"{s}_shin", 0) - at(f"{s}_thigh", 0)) + np.linalg.norm(at(f"{s}_foot", 0) - at(f"{s}_shin", 0))
                       for s in ("right", "left")])  # fmt: skip
    k_leg = 1.2 * (0.44 + 0.44) / leg_sim
    ankle_rig = 0.0 + 1.2 * 0.1  # the object at z = 0, scaled 1.2; the feet bones' heads at 0.1
    ankle_sim = min(at("right_foot", 0)[2], at("left_foot", 0)[2])
    fps = scene.render.fps / scene.render.fps_base
    for k in range(0, rec.n_frames, 37):
        frame = 1 + (rec.time[k] - rec.time[0]) * fps
        scene.frame_set(int(frame), subframe=frame - int(frame))

        def head(name: str) -> np.ndarray:
            return np.array(arm.matrix_world @ arm.pose.bones[bone_name(name, naming)].head)

        hips = head("Hips")
        assert np.abs(hips[:2] - at("pelvis", k)[:2]).max() < 1e-4
        assert hips[2] == pytest.approx(ankle_rig + k_leg * (at("pelvis", k)[2] - ankle_sim), abs=1e-4)
        for side in ("Right", "Left"):
            body = side.lower()
            assert np.abs(head(f"{side}Hand") - at(f"{body}_hand", k)).max() < 1e-4, (side, k)
            foot = head(f"{side}Foot")
            assert np.abs(foot[:2] - at(f"{body}_foot", k)[:2]).max() < 1e-4, (side, k)
            assert foot[2] == pytest.approx(
                ankle_rig + k_leg * (at(f"{body}_foot", k)[2] - ankle_sim), abs=1e-4
            )
        # The trunk bone points along the body's trunk (torso to head), as the pelvis's along pelvis to torso.
        for bone, (body, child) in (("Spine", ("torso", "head")), ("Hips", ("pelvis", "torso"))):
            pb = arm.pose.bones[bone_name(bone, naming)]
            d_bone = np.array(arm.matrix_world @ pb.tail - arm.matrix_world @ pb.head)
            d_body = at(child, k) - at(body, k)
            assert np.abs(d_bone / np.linalg.norm(d_bone) - d_body / np.linalg.norm(d_body)).max() < 1e-4, (
                bone,
                k,
            )


@pytest.mark.parametrize("naming", ["MIXAMO", "MPFB"])
def test_unfitted_user_rig_limbs_point_along_the_recorded_segments(
    scene, humanoid_recording: Path, naming
) -> None:
    """With "Fit to rig" off: the body's joint angles exactly, the hips on the recorded pelvis."""
    rec = load(humanoid_recording)
    arm = _bake_user_rig(scene, humanoid_recording, naming, fit=False)
    # No built-in body for a player baked onto a user rig.
    assert not any(o.type == "ARMATURE" and o != arm for o in scene.objects)
    names = rec.meta["players"][0]["body_names"]
    fps = scene.render.fps / scene.render.fps_base
    for k in range(0, rec.n_frames, 37):
        frame = 1 + (rec.time[k] - rec.time[0]) * fps
        scene.frame_set(int(frame), subframe=frame - int(frame))
        for bone, (body, child) in _SEGMENTS.items():
            pb = arm.pose.bones[bone_name(bone.removeprefix("mixamorig:"), naming)]
            d_bone = np.array(arm.matrix_world @ pb.tail - arm.matrix_world @ pb.head)
            d_body = rec.body_pos[0, k, names.index(child)] - rec.body_pos[0, k, names.index(body)]
            d_bone /= np.linalg.norm(d_bone)
            d_body /= np.linalg.norm(d_body)
            assert np.abs(d_bone - d_body).max() < 1e-4, (bone, k, d_bone, d_body)
        hips = np.array(arm.matrix_world @ arm.pose.bones[bone_name("Hips", naming)].head)
        assert np.abs(hips - rec.body_pos[0, k, names.index("pelvis")]).max() < 1e-4


def test_user_rig_keeps_its_own_action_and_reports_missing_bones(scene, humanoid_recording: Path) -> None:
    arm = user_rig(scene)
    arm.animation_data_create()
    own = bpy.data.actions.new("user walk")
    arm.animation_data.action = own
    s = scene.tabletennis
    s.player_0.rig = arm
    s.recording_path = str(humanoid_recording)
    assert bpy.ops.tabletennis.bake() == {"FINISHED"}
    assert own.name in bpy.data.actions and own.use_fake_user
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    arm.data.edit_bones.remove(arm.data.edit_bones["mixamorig:LeftForeArm"])
    bpy.ops.object.mode_set(mode="OBJECT")
    with pytest.raises(RuntimeError, match="no bone 'mixamorig:LeftForeArm' \\(for body 'left_lower_arm'\\)"):
        bpy.ops.tabletennis.bake()
    assert own.name in bpy.data.actions


def test_a_users_own_track_named_like_the_bakes_is_left_alone(scene, humanoid_recording: Path) -> None:
    """The add-on knows its bake track by its Actions, not by the name "TT Bake" (NLA track names need not be
    unique: a user's may have it too)."""
    arm = user_rig(scene)
    arm.keyframe_insert("location", frame=1)
    arm.keyframe_insert("location", frame=20)
    own = arm.animation_data.action
    arm.animation_data.action = None
    track = arm.animation_data.nla_tracks.new()
    track.name = "TT Bake"
    track.strips.new("user strip", 1, own)
    s = scene.tabletennis
    s.player_0.rig = arm
    s.recording_path = str(humanoid_recording)
    for _ in range(2):  # a bake and a re-bake
        assert bpy.ops.tabletennis.bake() == {"FINISHED"}, s.status
        tracks = list(arm.animation_data.nla_tracks)
        assert len(tracks) == 2 and track in tracks and track.name == "TT Bake"
        assert [strip.action for strip in track.strips] == [own] and not own.get("tts_bake")
        (bake,) = [t for t in tracks if t != track]
        assert bake.strips and all(strip.action.get("tts_bake") for strip in bake.strips)
