"""Baking a Recording: ball, paddles, characters, score text and markers, as one slotted Action
(an Action per object before Blender 4.4).

Recording time t maps to frame `frame_start + (t - time[0]) * fps`. Every recording sample gets a
key (sub-frame keys where rate_hz is not the scene's fps), and the ball and paddles also get keys at
the exact sub-frame times of hits and bounces, with LINEAR interpolation, so the ball touches the
table and the paddle at any frame rate.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field

import bpy
import numpy as np

from . import keys, pose_math, rig, scene_parts

CONTACT_EVENTS = ("hit", "bounce", "net", "floor")
MARKER_EVENTS = ("serve", "hit", "bounce", "fault", "let", "point", "void")
MARKERS_PROP = "tts_markers"
PARTS = ("players", "paddles", "ball", "markers", "score")
# Blender's frame range (scene.frame_start / frame_end limits, MAXFRAME).
MIN_FRAME, MAX_FRAME = 0, 1048574


@dataclass
class CharacterTarget:
    """Where a humanoid player's motion goes: the built-in rig, or a user's armature and bone map."""

    armature: bpy.types.Object | None = None  # None: the built-in rig
    bone_map: str = "MIXAMO"
    custom_map: dict[str, str] | None = None
    rest_facing: tuple[float, float, float] = (0.0, -1.0, 0.0)  # the user rig's forward in world, rest pose


@dataclass
class BakeResult:
    action: bpy.types.Action | None
    frame_start: int
    frame_end: int
    n_keys: int
    seconds: float
    objects: list[str] = field(default_factory=list)


def frames_of(times: np.ndarray, t0: float, fps: float, frame_start: int) -> np.ndarray:
    return frame_start + (np.asarray(times, dtype=float) - t0) * fps


# Blender merges keys closer than 0.01 frames (BEZT_BINARYSEARCH_THRESH): keep keys farther apart.
MIN_KEY_GAP_FRAMES = 0.02


def _merge(
    times: np.ndarray, values: np.ndarray, extra_t: list[float], extra_v: list, min_gap_s: float
) -> tuple:
    """Samples plus extra (time, value) keys in time order.

    An extra key closer than `min_gap_s` to an earlier extra is left out, and samples that close to an
    extra are replaced by it (Blender would merge the two keys).
    """
    if not extra_t:
        return times, values
    keep = [0]
    for i in range(1, len(extra_t)):
        if extra_t[i] - extra_t[keep[-1]] >= min_gap_s:
            keep.append(i)
    et = np.asarray(extra_t)[keep]
    ev = np.asarray(extra_v, dtype=float).reshape(len(extra_t), -1)[keep]
    near = np.min(np.abs(times[:, None] - et[None, :]), axis=1) < min_gap_s
    t = np.concatenate([times[~near], et])
    v = np.concatenate([values[~near].reshape(int((~near).sum()), -1), ev])
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


def _sample_between(rec_t: np.ndarray, t: float) -> tuple[int, float]:
    """Index k of the last sample at or before t, and the fraction of the way to sample k + 1."""
    k = int(np.clip(np.searchsorted(rec_t, t, side="right") - 1, 0, len(rec_t) - 2))
    return k, float((t - rec_t[k]) / (rec_t[k + 1] - rec_t[k]))


def ball_keys(rec, min_gap_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Key times, positions and orientations of the ball, contact events included at their exact times."""
    et, ep, eq = [], [], []
    for e in rec.events:
        if e["kind"] in CONTACT_EVENTS and rec.time[0] <= e["t"] <= rec.time[-1]:
            k, u = _sample_between(rec.time, e["t"])
            et.append(e["t"])
            ep.append(e["pos"])
            eq.append(pose_math.lerp_quat(rec.ball_quat[k], rec.ball_quat[k + 1], u))
    t, pos = _merge(rec.time, rec.ball_pos, et, ep, min_gap_s)
    _, quat = _merge(rec.time, rec.ball_quat, et, eq, min_gap_s)
    return t, pos, pose_math.continuous(quat)


def paddle_keys(rec, player: int, min_gap_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Key times, positions and orientations of a paddle, its hits included at their exact times.

    Between samples the ball world moves a paddle at its recorded velocity, so the paddle at a hit
    is `pos_k + vel_k (t - t_k)`.
    """
    et, ep, eq = [], [], []
    for e in rec.events:
        if e["kind"] == "hit" and e["player"] == player and rec.time[0] <= e["t"] <= rec.time[-1]:
            k, u = _sample_between(rec.time, e["t"])
            et.append(e["t"])
            ep.append(rec.paddle_pos[player, k] + rec.paddle_vel[player, k] * (e["t"] - rec.time[k]))
            eq.append(pose_math.lerp_quat(rec.paddle_quat[player, k], rec.paddle_quat[player, k + 1], u))
    t, pos = _merge(rec.time, rec.paddle_pos[player], et, ep, min_gap_s)
    _, quat = _merge(rec.time, rec.paddle_quat[player], et, eq, min_gap_s)
    return t, pos, pose_math.continuous(quat)


def _object_frame(obj: bpy.types.Object) -> tuple[np.ndarray, np.ndarray, float]:
    """World rotation, translation and (uniform) scale of `obj`."""
    m = np.array(obj.matrix_world)
    scale = float(np.cbrt(abs(np.linalg.det(m[:3, :3]))))
    return m[:3, :3] / scale, m[:3, 3], scale


def bone_channels(
    rec, player: int, arm: bpy.types.Object, bone_map: dict[str, str], facing: np.ndarray
) -> dict:
    """Pose-bone channels that put each mapped bone where its body is: {bone: (quats (T, 4), loc or None)}.

    A bone's world rotation is G(t) = B(t) B0^-1 S^-1 R_rest: the body's rotation away from its zero
    pose (B0, facing the rig's way) applied to the bone's rest, where S swings the body's zero-pose
    segment onto the bone's rest direction (identity for the built-in rig; a T-posed arm for others).
    Channels are relative to the rest bone and to the nearest mapped ancestor's pose; unmapped bones
    in between keep their rest pose. Only the pelvis's bone gets location keys.
    """
    idx = rig.body_index(rec.meta["players"][player]["body_names"])
    rot_w, trans_w, scale_w = _object_frame(arm)
    bones = arm.data.bones
    rest_rot = {}
    rest_head = {}
    for body, bone in bone_map.items():
        m = np.array(bones[bone].matrix_local)
        rest_rot[body] = m[:3, :3] / np.linalg.norm(m[:3, :3], axis=0)
        rest_head[body] = m[:3, 3]
    frame0 = pose_math.quat_to_matrix(rec.body_quat[player, 0])
    pos0 = rec.body_pos[player, 0]
    swings: dict[str, np.ndarray] = {}
    for body in rig.BODY_NAMES:
        child = rig.SEGMENT_CHILD.get(body)
        if body in rig.UPRIGHT or body not in bone_map:
            swings[body] = np.eye(3)
        elif child in bone_map:
            seg = frame0[idx[body]].T @ (
                pos0[idx[child]] - pos0[idx[body]]
            )  # zero-pose direction, body frame
            bone_dir = rot_w @ (rest_head[child] - rest_head[body])
            swings[body] = pose_math.swing(facing @ seg, bone_dir)
        else:
            swings[body] = swings[rig.PARENTS[body]]
    world_rot = pose_math.quat_to_matrix(rec.body_quat[player])  # (T, B, 3, 3)
    arm_rot: dict[str, np.ndarray] = {}
    for body in bone_map:
        constant = facing.T @ swings[body].T @ rot_w @ rest_rot[body]
        arm_rot[body] = rot_w.T @ world_rot[:, idx[body]] @ constant
    out = {}
    for body, bone in bone_map.items():
        ancestor = _mapped_ancestor(bones[bone], bone_map)
        if ancestor is None:
            basis = rest_rot[body].T @ arm_rot[body]
        else:
            basis = (
                rest_rot[body].T @ rest_rot[ancestor] @ np.swapaxes(arm_rot[ancestor], -1, -2) @ arm_rot[body]
            )
        loc = None
        if body == "pelvis":
            head = (rec.body_pos[player, :, idx["pelvis"]] - trans_w) @ rot_w / scale_w
            loc = (head - rest_head[body]) @ rest_rot[body]
        out[bone] = (pose_math.continuous(pose_math.matrix_to_quat(basis)), loc)
    return out


def _mapped_ancestor(bone: bpy.types.Bone, bone_map: dict[str, str]) -> str | None:
    by_bone = {v: k for k, v in bone_map.items()}
    parent = bone.parent
    while parent is not None:
        if parent.name in by_bone:
            return by_bone[parent.name]
        parent = parent.parent
    return None


def _rig_signature(rec, player: int) -> str:
    rest = rig.zero_pose(rec, player)
    return json.dumps({b: np.round(h, 5).tolist() for b, h in rest.heads.items()})


def _builtin_rig(scene: bpy.types.Scene, rec, player: int) -> bpy.types.Object:
    """The built-in rig for `player`, rebuilt only when the player's body (height, stance) changed."""
    role = f"rig_{player}"
    signature = _rig_signature(rec, player)
    arm = scene_parts.find(scene, role)
    if arm is not None and arm.get("tts_signature") != signature:
        for child in list(arm.children):
            if scene_parts.ROLE in child:
                scene_parts.remove_object(child)
        scene_parts.remove_object(arm)
        arm = None
    if arm is None:
        arm = rig.build_builtin_rig(
            f"TT Player {player}", rec, player, scene_parts.collection(scene, "Match")
        )
        arm[scene_parts.ROLE] = role
        arm["tts_signature"] = signature
        for child in arm.children:
            child[scene_parts.ROLE] = f"rig_{player}_body"
    info = rec.meta["players"][player]  # who the rig is, for Export Skill Clip
    arm["tts_handedness"] = info["handedness"]
    arm["tts_height_m"] = float(info["height_m"])
    return arm


def _score_labels(rec) -> list[tuple[float, str]]:
    """(start time, label) for each score shown: 0 - 0, then the score after each point."""
    n_games = int(rec.meta.get("settings", {}).get("n_games", 1) or 1)
    labels = [(float(rec.time[0]), "0 - 0")]
    for e in rec.events:
        if e["kind"] == "point":
            a, b = e["score"]
            text = f"{a} - {b}"
            if n_games > 1:
                text = f"({e['games'][0]}-{e['games'][1]})  {text}"
            labels.append((float(e["t"]), text))
    return labels


def _bake_score(scene, writer: keys.ActionWriter, rec, to_frame) -> list[bpy.types.Object]:
    for obj in scene_parts.owned(scene):
        if obj[scene_parts.ROLE].startswith("score_"):
            scene_parts.remove_object(obj)
    labels = _score_labels(rec)
    end = to_frame(rec.time[-1]) + 1
    objs = []
    for i, (t, label) in enumerate(labels):
        obj = scene_parts.score_text(scene, label, i)
        start = to_frame(t)
        stop = to_frame(labels[i + 1][0]) if i + 1 < len(labels) else end
        first = to_frame(rec.time[0])
        frames, hidden = [first], [0.0 if i == 0 else 1.0]
        if i > 0:
            frames.append(start)
            hidden.append(0.0)
        frames.append(max(stop, frames[-1] + 1e-3))
        hidden.append(1.0 if i + 1 < len(labels) else 0.0)
        bag = writer.bind(obj)
        for path in ("hide_render", "hide_viewport"):
            writer.curves(bag, path, np.asarray(frames), np.asarray(hidden), "CONSTANT")
        objs.append(obj)
    return objs


def _bake_markers(scene: bpy.types.Scene, rec, to_frame) -> None:
    """Timeline markers at events; only markers an earlier bake made (by name and frame) are replaced."""
    old = json.loads(scene.get(MARKERS_PROP, "[]"))
    for name, frame in old:
        marker = next((m for m in scene.timeline_markers if m.name == name and m.frame == frame), None)
        if marker is not None:
            scene.timeline_markers.remove(marker)
    made = []
    for e in rec.events:
        if e["kind"] not in MARKER_EVENTS:
            continue
        name = e["kind"]
        if "player" in e:
            name += f" P{e['player']}"
        if e["kind"] == "bounce":
            name += f" side {e['side']}"
        if e["kind"] == "hit" and e.get("skill"):
            name += f" {e['skill']}"
        if e["kind"] == "point":
            name += f" P{e['winner']} {e['score'][0]}-{e['score'][1]}"
        frame = int(round(float(to_frame(e["t"]))))
        scene.timeline_markers.new(name, frame=frame)
        made.append([name, frame])
    scene[MARKERS_PROP] = json.dumps(made)


def check_frame_range(rec, fps: float, frame_start: int) -> tuple[int, int]:
    """The bake's first and last frame; ValueError when they fall outside Blender's frame range."""
    first = int(np.floor(frames_of(rec.time[0], rec.time[0], fps, frame_start)))
    last = int(np.ceil(frames_of(rec.time[-1], rec.time[0], fps, frame_start)))
    if first < MIN_FRAME or last > MAX_FRAME:
        raise ValueError(
            f"frame range {first}-{last} ({rec.time[-1] - rec.time[0]:.1f} s at {fps:g} fps from frame "
            f"{frame_start}) is outside Blender's frames {MIN_FRAME}-{MAX_FRAME}: change the start frame"
        )
    return first, last


def bake(
    scene: bpy.types.Scene,
    rec,
    frame_start: int = 1,
    characters: dict[int, CharacterTarget] | None = None,
    set_frame_range: bool = True,
    parts: tuple[str, ...] = PARTS,
    fps: float | None = None,
) -> BakeResult:
    """Bake `rec` into the scene: the add-on's own objects (made when missing) and any user rigs given.

    Only the `parts` named are baked; the others are left as they are (an earlier bake of them stays).
    `fps` (when given) becomes the scene's frame rate. Nothing changes when the frame range is invalid.
    """
    t_start = time.perf_counter()
    unknown = set(parts) - set(PARTS)
    if unknown:
        raise ValueError(f"bake: unknown parts {sorted(unknown)}; known: {', '.join(PARTS)}")
    characters = characters or {}
    if fps is not None and not (float(fps).is_integer() and 1 <= fps <= 1000):
        raise ValueError(f"frame rate {fps:g}: must be a whole number of frames per second, 1 to 1000")
    if rec.n_frames < 2:
        raise ValueError("the recording has fewer than 2 samples: nothing to bake")
    new_fps = fps
    fps = float(fps) if fps else scene.render.fps / scene.render.fps_base
    first, last = check_frame_range(rec, fps, frame_start)
    if new_fps:
        scene.render.fps, scene.render.fps_base = int(new_fps), 1.0
    t0 = float(rec.time[0])

    def to_frame(t):
        return frames_of(t, t0, fps, frame_start)

    arena = rec.meta["arena"]
    ball = scene_parts.ball(scene, float(arena["ball"]["radius_m"])) if "ball" in parts else None
    targets: list[bpy.types.Object] = [ball] if ball else []
    paddles = (
        [scene_parts.paddle(scene, p, arena["paddle"]) for p in range(rec.n_players)]
        if "paddles" in parts
        else []
    )
    targets += paddles
    rigs: dict[int, tuple[bpy.types.Object, dict[str, str], np.ndarray]] = {}
    for p, info in enumerate(rec.meta["players"] if "players" in parts else ()):
        builtin = scene_parts.find(scene, f"rig_{p}")
        target = characters.get(p)
        if info["kind"] != "humanoid" or not info["body_names"] or (target and target.armature):
            if builtin is not None:  # this player has no built-in body in this bake
                for child in list(builtin.children):
                    scene_parts.remove_object(child)
                scene_parts.remove_object(builtin)
        if info["kind"] != "humanoid" or not info["body_names"]:
            continue
        if target is not None and target.armature is not None:
            arm = target.armature
            bone_map = rig.resolve_bone_map(arm, target.bone_map, target.custom_map)
            facing = rig.facing_matrix(np.asarray(target.rest_facing))
            keys.keep_user_action(arm)
        else:
            arm = _builtin_rig(scene, rec, p)
            bone_map = dict(rig.BONE_MAPS["BUILTIN"])
            facing = rig.zero_pose(rec, p).facing
        rigs[p] = (arm, bone_map, facing)
        targets.append(arm)
    scores = [o for o in scene_parts.owned(scene) if o.get(scene_parts.ROLE, "").startswith("score_")]
    old_actions = keys.previous_bake_actions(targets + (scores if "score" in parts else []))

    writer = keys.ActionWriter("TT Bake")
    if ball is not None:
        bag = writer.bind(ball)
        t, pos, quat = ball_keys(rec, MIN_KEY_GAP_FRAMES / fps)
        writer.curves(bag, "location", to_frame(t), pos, group="Ball")
        writer.curves(bag, "rotation_quaternion", to_frame(t), quat, group="Ball")
    for p, obj in enumerate(paddles):
        bag = writer.bind(obj)
        t, pos, quat = paddle_keys(rec, p, MIN_KEY_GAP_FRAMES / fps)
        writer.curves(bag, "location", to_frame(t), pos, group="Paddle")
        writer.curves(bag, "rotation_quaternion", to_frame(t), quat, group="Paddle")
    frames = to_frame(rec.time)
    for p, (arm, bone_map, facing) in rigs.items():
        for pb in arm.pose.bones:
            if pb.name in bone_map.values():
                pb.rotation_mode = "QUATERNION"
        bag = writer.bind(arm)
        for bone, (quats, loc) in bone_channels(rec, p, arm, bone_map, facing).items():
            path = f'pose.bones["{bone}"]'
            writer.curves(bag, f"{path}.rotation_quaternion", frames, quats, group=bone)
            if loc is not None:
                writer.curves(bag, f"{path}.location", frames, loc, group=bone)
    if "score" in parts:
        _bake_score(scene, writer, rec, to_frame)
    if "markers" in parts:
        _bake_markers(scene, rec, to_frame)
    keys.remove_unused(old_actions)
    writer.discard_if_empty()  # only markers baked: no keys, no Action
    if set_frame_range:
        scene.frame_start, scene.frame_end = first, last
    scene["tts_fps"] = fps
    return BakeResult(
        writer.action, first, last, writer.n_keys, time.perf_counter() - t_start, [o.name for o in targets]
    )
