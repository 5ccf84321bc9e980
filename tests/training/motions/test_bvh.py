"""Mocap import: BVH files written here (a CMU-style arms-down skeleton and a Mixamo-style T-pose) are
retargeted onto the humanoid; bad files and maps get errors that say what is wrong."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest

from sim_backend.skill.motion_clip import load_clip
from sim_backend.world.body_world import build_body_world
from sim_backend.world.humanoid import BODY_NAMES, PlayerConfig
from training.motions.__main__ import main
from training.motions.bvh import BvhError, load_bvh, parse_bvh
from training.motions.retarget import BoneMap, retarget

# docs/bodies.md: each body's parent.
PARENT = {
    "torso": "pelvis", "head": "torso", "right_upper_arm": "torso", "right_lower_arm": "right_upper_arm",
    "right_hand": "right_lower_arm", "left_upper_arm": "torso", "left_lower_arm": "left_upper_arm",
    "left_hand": "left_lower_arm", "right_thigh": "pelvis", "right_shin": "right_thigh",
    "right_foot": "right_shin", "left_thigh": "pelvis", "left_shin": "left_thigh", "left_foot": "left_shin",
}  # fmt: skip
CM = 100.0


def _to_bvh_axes(v):
    """Our (forward x, left y, up z) to BVH's Y-up, facing +Z: (x_b, y_b, z_b) = (y, z, x)."""
    return np.array([v[1], v[2], v[0]])


def _write(path, offsets, frames, frame_time, names=None):
    """A BVH file of the 15 bodies in tree order with `offsets` (cm), `frames` (n, channels) values."""
    bones = list(BODY_NAMES)
    names = names or {b: b for b in bones}
    kids = {b: [c for c in bones if PARENT.get(c) == b] for b in bones}
    lines = ["HIERARCHY"]

    def emit(b, depth):
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {names[b]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {' '.join(f'{x:.6f}' for x in offsets[b])}")
        ch = (
            "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
            if depth == 0
            else "3 Zrotation Xrotation Yrotation"
        )
        lines.append(f"{pad}  CHANNELS {ch}")
        for c in kids[b]:
            emit(c, depth + 1)
        if not kids[b]:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 -5 0", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    emit(bones[0], 0)
    lines += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {frame_time}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in frames]
    path.write_text("\n".join(lines) + "\n")


def _xyz_euler(quat):
    """Intrinsic x-y-z angles (rad) of a (w, x, y, z) quaternion: R = Rx(a) Ry(b) Rz(c)."""
    m = np.empty(9)
    mujoco.mju_quat2Mat(m, quat)
    r = m.reshape(3, 3)
    return math.atan2(-r[1, 2], r[2, 2]), math.asin(np.clip(r[0, 2], -1, 1)), math.atan2(-r[0, 1], r[0, 0])


@pytest.fixture(scope="module")
def world():
    return build_body_world([PlayerConfig()])


def _cmu_style(world, qpos):
    """BVH channel values of qpos on a skeleton with the humanoid's own bone offsets, arms down at rest.

    BVH Z, X, Y rotations are our x, y, z hinges (same axes after the Y-up axis swap), in that order."""
    model = world.model
    offsets = {b: _to_bvh_axes(model.body(f"p0_{b}").pos) * CM for b in BODY_NAMES}
    offsets["pelvis"] = np.zeros(3)
    jnt = {model.joint(j).name.removeprefix("p0_"): j for j in range(model.njnt)}
    rows = []
    for q in qpos:
        row = [*(_to_bvh_axes(q[:3]) * CM), *np.degrees(_xyz_euler(q[3:7]))]
        for b in BODY_NAMES[1:]:
            angles = [0.0, 0.0, 0.0]
            for k, axis in enumerate("xyz"):
                for name in (
                    f"{b.replace('_upper_arm', '_shoulder').replace('_thigh', '_hip').replace('_foot', '_ankle').replace('_hand', '_wrist')}_{axis}",
                ):
                    if name in jnt:
                        angles[k] = q[model.jnt_qposadr[jnt[name]]]
            single = {
                "right_lower_arm": "right_elbow",
                "left_lower_arm": "left_elbow",
                "right_shin": "right_knee",
                "left_shin": "left_knee",
            }
            if b in single:
                angles[1] = q[model.jnt_qposadr[jnt[single[b]]]]
            if b == "torso":
                angles = [q[model.jnt_qposadr[jnt[f"abdomen_{a}"]]] for a in "xyz"]
            if b == "head":
                angles = [q[model.jnt_qposadr[jnt[f"neck_{a}"]]] for a in "xyz"]
            row += list(np.degrees(angles))
        rows.append(row)
    return offsets, np.array(rows)


def _first_frame_aligned(pos):
    """Positions relative to the first frame's pelvis, turned so its hip line (right to left thigh) is +y."""
    hips = pos[0, BODY_NAMES.index("left_thigh")] - pos[0, BODY_NAMES.index("right_thigh")]
    yaw = math.atan2(hips[1], hips[0]) - math.pi / 2
    c, s = math.cos(-yaw), math.sin(-yaw)
    rel = pos - pos[0, 0] * [1, 1, 0]
    return rel @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T


def _identity_map():
    return {"bones": {b: b for b in BODY_NAMES}}


def test_cmu_style_clip_retargets_onto_the_same_joint_positions(world, library, tmp_path):
    source = library["forehand_drive_08"]
    qpos = source.qpos[::4]  # 30 Hz, as many mocap exports are
    offsets, frames = _cmu_style(world, qpos)
    _write(tmp_path / "drive.bvh", offsets, frames, 4 / source.fps)
    clip = retarget(load_bvh(tmp_path / "drive.bvh"), BoneMap(_identity_map()["bones"]), "forehand_drive")
    # Forward kinematics of the source pose, computed by MuJoCo, at the BVH's frame times.
    data = mujoco.MjData(world.model)
    expected = []
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(world.model, data)
        expected.append(data.xpos[world.players[0].body_ids].copy())
    # The importer places the first frame on player 0's stance, facing the table: compare both in the
    # frame of their own first pelvis and hip line.
    got, want = _first_frame_aligned(clip.body_pos[::4]), _first_frame_aligned(np.array(expected))
    worst = float(np.linalg.norm(got - want, axis=2).max())
    assert worst < 0.01
    assert clip.fps >= 60 and clip.skill == "forehand_drive"


def test_mixamo_style_t_pose_skeleton_is_scaled_and_its_arms_hang(tmp_path):
    # A 10 % smaller, T-posed skeleton in cm with Mixamo names; frame 0 drops the arms to the sides.
    names = {b: "mixamorig:" + "".join(w.title() for w in b.split("_")) for b in BODY_NAMES}
    if True:
        s = 0.9 * CM
        off = {
            "pelvis": (0, 0, 0), "torso": (0, 0.236, 0), "head": (0, 0.224, 0),
            "right_upper_arm": (-0.18, 0.24, 0), "right_lower_arm": (-0.275, 0, 0), "right_hand": (-0.21, 0, 0),
            "left_upper_arm": (0.18, 0.24, 0), "left_lower_arm": (0.275, 0, 0), "left_hand": (0.21, 0, 0),
            "right_thigh": (-0.085, 0, 0), "right_shin": (0, -0.4215, 0), "right_foot": (0, -0.41, 0),
            "left_thigh": (0.085, 0, 0), "left_shin": (0, -0.4215, 0), "left_foot": (0, -0.41, 0),
        }  # fmt: skip
        offsets = {b: np.array(v) * s for b, v in off.items()}
        n_ch = 6 + 3 * 14
        frames = np.zeros((10, n_ch))
        frames[:, 1] = 0.95 * s
        # Z rotation (about the forward axis) of the shoulders brings the arms down: right +80, left -80 deg.
        cols = {b: 6 + 3 * i for i, b in enumerate(BODY_NAMES[1:])}
        frames[:, cols["right_upper_arm"]] = 80
        frames[:, cols["left_upper_arm"]] = -80
        _write(tmp_path / "t.bvh", offsets, frames, 1 / 30, names)
    bone_map = tmp_path / "map.json"
    bone_map.write_text(json.dumps({"bones": names}))
    assert (
        main(
            [
                "import-bvh",
                str(tmp_path / "t.bvh"),
                "--skill",
                "ready",
                "--map",
                str(bone_map),
                "--out",
                str(tmp_path / "t.npz"),
            ]
        )
        == 0
    )
    clip = load_clip(tmp_path / "t.npz")
    pelvis, hand, shoulder = (BODY_NAMES.index(b) for b in ("pelvis", "right_hand", "right_upper_arm"))
    # Arms hang: hand well below the shoulder; feet on the floor at the humanoid's ankle height.
    assert np.all(clip.body_pos[:, hand, 2] < clip.body_pos[:, shoulder, 2] - 0.35)
    assert abs(clip.body_pos[0, BODY_NAMES.index("right_foot"), 2] - 0.055) < 0.02
    assert abs(clip.body_pos[0, pelvis, 0] - -1.82) < 0.01


def test_bad_files_and_maps_are_named(tmp_path, world):
    offsets, frames = _cmu_style(world, world.ready_qpos()[None])
    _write(tmp_path / "ok.bvh", offsets, frames, 1 / 120)
    bvh = load_bvh(tmp_path / "ok.bvh")
    with pytest.raises(BvhError, match=r"unknown bones .*'Hips'"):
        retarget(bvh, BoneMap({**_identity_map()["bones"], "pelvis": "Hips"}), "ready")
    partial = {b: b for b in BODY_NAMES if b != "left_foot"}
    with pytest.raises(BvhError, match=r"can't be mapped: no bone given for bodies \['left_foot'\]"):
        retarget(bvh, BoneMap(partial), "ready")
    with pytest.raises(BvhError, match="does not have"):
        retarget(bvh, BoneMap({**_identity_map()["bones"], "tail": "pelvis"}), "ready")
    text = (tmp_path / "ok.bvh").read_text()
    with pytest.raises(
        BvhError, match="missing channels: 1 frames x 48 channels need 48 values, the file has 47"
    ):
        parse_bvh(text.rsplit(" ", 1)[0] + "\n")
    with pytest.raises(BvhError, match="missing channels: root pelvis has no X/Y/Z position"):
        parse_bvh(
            text.replace("CHANNELS 6 Xposition Yposition Zposition", "CHANNELS 3", 1).replace(
                text.splitlines()[-1], " ".join(text.splitlines()[-1].split()[3:])
            )
        )
