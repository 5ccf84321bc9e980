"""Baking onto a user's rig through a bone map: a T-posed, Mixamo-named rig with other proportions.

The expected numbers are hand computations from the recording: each mapped limb bone must point
along its body segment (shoulder -> elbow, ...) and the hips must sit on the recorded pelvis.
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


@pytest.mark.parametrize("naming", ["MIXAMO", "MPFB"])
def test_user_rig_limbs_point_along_the_recorded_segments(scene, humanoid_recording: Path, naming) -> None:
    rec = load(humanoid_recording)
    arm = user_rig(scene, naming)
    s = scene.tabletennis
    s.player_0.rig = arm
    s.player_0.bone_map = naming
    s.player_0.rest_facing = "-Y"
    s.recording_path = str(humanoid_recording)
    assert bpy.ops.tabletennis.bake() == {"FINISHED"}, s.status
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
