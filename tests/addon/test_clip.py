"""Export Skill Clip from an action, USD export of the character as UsdSkel, and undo of a bake.

The clip round trip is checked against the recording: baking a recording onto a rig and exporting
the rig's action must give back the recorded joint angles, root and body positions. The clip is then
loaded by the motion library's own reader (sim_backend.skill.motion_clip.load_clip, under the main .venv).
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import bpy
import numpy as np
import pytest
from mathutils import Quaternion

from tests.addon.helpers import load
from tests.addon.test_retarget import user_rig

ROOT = Path(__file__).resolve().parents[2]
LAST_FRAME = 41  # frames 1-41 at 60 fps: the first 2/3 s of the recording, 81 samples at 120 Hz


def _bake(scene, path: Path) -> None:
    scene.render.fps, scene.render.fps_base = 60, 1.0
    scene.tabletennis.recording_path = str(path)
    assert bpy.ops.tabletennis.bake() == {"FINISHED"}, scene.tabletennis.status


def _load_with_the_library(path: Path) -> str:
    code = (
        "import sys; from sim_backend.skill.motion_clip import load_clip; c = load_clip(sys.argv[1]); "
        "print(c.n_frames, c.skill, c.contact_frame, c.fps)"
    )
    done = subprocess.run(
        [str(ROOT / ".venv" / "bin" / "python"), "-c", code, str(path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout.strip()


def _check_round_trip(path: Path, rec) -> None:
    with np.load(path) as z:
        qpos, body_pos = z["qpos"], z["body_pos"]
    n = qpos.shape[0]
    assert n == 2 * (LAST_FRAME - 1) + 1  # 120 fps from 60 fps frames 1-41
    want = rec.qpos[0][:n]
    assert np.abs(qpos[:, :3] - want[:, :3]).max() < 1e-4
    for k in range(0, n, 10):  # the root turns as recorded (either quaternion sign)
        diff = Quaternion(qpos[k, 3:7]).rotation_difference(Quaternion(want[k, 3:7])).angle
        assert diff < 1e-4, k
    assert np.abs(qpos[:, 7:] - want[:, 7:]).max() < 1e-4
    assert np.abs(body_pos - rec.body_pos[0, :n]).max() < 1e-4


def test_clip_from_the_built_in_rigs_action(scene, humanoid_recording: Path, tmp_path: Path) -> None:
    rec = load(humanoid_recording)
    _bake(scene, humanoid_recording)
    out = tmp_path / "stroke.npz"
    result = bpy.ops.tabletennis.export_action_clip(
        player="0",
        skill="forehand_drive",
        fps=120,
        frame_start=1,
        frame_end=LAST_FRAME,
        contact_frame=21,
        recentre=False,
        filepath=str(out),
    )
    assert result == {"FINISHED"}, scene.tabletennis.status
    _check_round_trip(out, rec)
    assert _load_with_the_library(out) == "81 forehand_drive 40 120.0"
    assert scene.frame_current == 1  # the scene is left where it was


def test_clip_through_the_bone_map_of_a_user_rig(scene, humanoid_recording: Path, tmp_path: Path) -> None:
    rec = load(humanoid_recording)
    arm = user_rig(scene)
    s = scene.tabletennis
    s.player_0.rig, s.player_0.bone_map, s.player_0.rest_facing = arm, "MIXAMO", "-Y"
    s.player_0.fit_rig = False  # the body's joint angles exactly (fitted, the rig's limbs reach instead)
    s.player_0.height_m = rec.meta["players"][0]["height_m"]
    _bake(scene, humanoid_recording)
    out = tmp_path / "footwork.npz"
    result = bpy.ops.tabletennis.export_action_clip(
        player="0",
        skill="split_step",
        fps=120,
        frame_start=1,
        frame_end=LAST_FRAME,
        recentre=False,
        filepath=str(out),
    )
    assert result == {"FINISHED"}, s.status
    _check_round_trip(out, rec)
    assert _load_with_the_library(out) == "81 split_step -1 120.0"
    # Recentred (the default), the first pelvis stands at player 0's ready stance, 1.82 m behind the net.
    bpy.ops.tabletennis.export_action_clip(
        player="0", skill="split_step", fps=60, frame_start=1, frame_end=LAST_FRAME, filepath=str(out)
    )
    with np.load(out) as z:
        assert np.abs(z["qpos"][0, :2] - [-1.82, 0.0]).max() < 0.01
        assert (
            np.abs(np.diff(z["qpos"][:, :2], axis=0) - np.diff(rec.qpos[0][:81:2, :2], axis=0)).max() < 1e-4
        )


def test_clip_export_reports_a_player_without_a_rig(scene, tmp_path: Path) -> None:
    with pytest.raises(RuntimeError, match="player 1 has no rig"):
        bpy.ops.tabletennis.export_action_clip(player="1", filepath=str(tmp_path / "x.npz"))
    assert not (tmp_path / "x.npz").exists()


def test_usd_export_writes_the_character_as_usdskel(scene, humanoid_recording: Path, tmp_path: Path) -> None:
    rec = load(humanoid_recording)
    _bake(scene, humanoid_recording)
    out = tmp_path / "match.usda"
    assert bpy.ops.tabletennis.export_usd(filepath=str(out)) == {"FINISHED"}
    text = out.read_text()
    assert 'def SkelRoot "TT_Player_0"' in text and "def Skeleton" in text and "def SkelAnimation" in text
    joints = re.search(r"uniform token\[\] joints = \[([^\]]*)\]", text).group(1)
    leaves = {j.strip().strip('"').rsplit("/", 1)[-1] for j in joints.split(",")}
    assert leaves == set(rec.meta["players"][0]["body_names"])
    # The skinned body is bound to the skeleton, and the animation is sampled at every frame.
    assert "skel:skeleton" in text and "primvars:skel:jointIndices" in text
    rotations = text[text.index("quatf[] rotations.timeSamples") :]
    times = [
        float(t) for t in re.findall(r"^\s+(\d+(?:\.\d+)?): \[", rotations[: rotations.index("}")], re.M)
    ]
    # Every frame from the first (Blender 5.0's exporter stops one short of frame_end).
    assert times == list(range(scene.frame_start, scene.frame_start + len(times)))
    assert times[-1] >= scene.frame_end - 1


def test_undo_takes_back_a_bake(scene, rally_recording: Path) -> None:
    cube = bpy.data.objects.new("user cube", bpy.data.meshes.new("user mesh"))
    scene.collection.objects.link(cube)
    bpy.ops.ed.undo_push(message="before the bake")
    _bake(scene, rally_recording)
    # Under -b an operator called from Python pushes no undo step; push the one the UI pushes after Bake.
    bpy.ops.ed.undo_push(message="Bake Recording")
    assert "TT Ball" in bpy.context.scene.objects
    assert bpy.ops.ed.undo() == {"FINISHED"}
    scene = bpy.context.scene  # undo reloads the file's data: fetch it again
    assert "TT Ball" not in scene.objects and "user cube" in scene.objects
    assert not [a for a in bpy.data.actions if a.get("tts_bake")]
    assert bpy.ops.ed.redo() == {"FINISHED"}
    assert "TT Ball" in bpy.context.scene.objects
