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
from mathutils import Matrix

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
    fit: bool = True  # fit the rig's proportions (`bone_channels`); False: the body's joint angles exactly


@dataclass
class BakeResult:
    action: bpy.types.Action | None
    frame_start: int
    frame_end: int
    n_keys: int
    seconds: float
    objects: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)  # what the user should know about this bake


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
    rec,
    player: int,
    arm: bpy.types.Object,
    bone_map: dict[str, str],
    facing: np.ndarray,
    fit: bool = False,
    starts: dict[str, np.ndarray] | None = None,
    short: dict[str, float] | None = None,
) -> dict:
    """Pose-bone channels that put each mapped bone where its body is: {bone: (quats (T, 4), loc or None)}.

    A bone's world rotation is G(t) = B(t) B0^-1 S^-1 R_rest: the body's rotation away from its zero
    pose (B0, facing the rig's way) applied to the bone's rest, where S swings the body's zero-pose
    segment onto the bone's rest direction (identity for the built-in rig; a T-posed arm for others).
    Channels are relative to the rest bone and to the nearest mapped ancestor's pose; unmapped bones
    in between keep their rest pose. Only the pelvis's bone gets location keys.

    `fit` (a user's rig, whose proportions are not the simulated body's): the pelvis's height is
    retargeted so that the rig's feet stand where its rest pose has them (`floor_map`), and each
    limb reaches (`reach`): the wrists to the body's wrists, the ankles to the body's ankles at the rig's
    own ankle height, so the paddle in the rig's hand is where the body's was and planted feet stay put.
    The limbs start where the rig's rest offsets carry them from their mapped ancestors; `starts` (body
    -> (T, 3) armature-space offsets) corrects that where the rig moves them otherwise (Rigify's shoulders
    ride its spine chain), and is filled with the estimates when given empty (`fit_limbs`). `short`, when
    given, gets per limb end the fraction of samples its goal was out of the rig's reach.
    """
    idx = rig.body_index(rec.meta["players"][player]["body_names"])
    rot_w, trans_w, scale_w = _object_frame(arm)
    bones = arm.data.bones
    constants, rest_rot, rest_head = bone_constants(rec, player, arm, bone_map, facing)
    world_rot = pose_math.quat_to_matrix(rec.body_quat[player])  # (T, B, 3, 3)
    arm_rot = {body: rot_w.T @ world_rot[:, idx[body]] @ constants[body] for body in bone_map}

    def to_armature(world: np.ndarray) -> np.ndarray:
        return (world - trans_w) @ rot_w / scale_w

    pelvis = rec.body_pos[player, :, idx["pelvis"]].copy()
    if fit:
        lift = floor_map(rec, player, arm, bone_map)
        pelvis[:, 2] = lift(pelvis[:, 2])
        heads = {"pelvis": to_armature(pelvis)}
        for body in rig.BODY_NAMES[1:]:  # parents first: each mapped bone's head carried by its ancestor
            ancestor = _mapped_ancestor(bones[bone_map[body]], bone_map) if body in bone_map else None
            if ancestor is not None and ancestor in heads:
                offset = rest_rot[ancestor].T @ (rest_head[body] - rest_head[ancestor])
                heads[body] = heads[ancestor] + arm_rot[ancestor] @ offset
        for upper, lower, end in LIMBS:
            if not all(b in heads for b in (upper, lower, end)):
                continue
            if _mapped_ancestor(bones[bone_map[end]], bone_map) != lower:
                continue
            if _mapped_ancestor(bones[bone_map[lower]], bone_map) != upper:
                continue
            if starts is not None:
                if upper in starts:
                    heads[upper] = heads[upper] + starts[upper]
                else:
                    starts[upper] = heads[upper].copy()  # the estimate, for the caller to correct
            goal = rec.body_pos[player, :, idx[end]].copy()
            if end.endswith("foot"):
                goal[:, 2] = lift(goal[:, 2])
            missed = reach(arm_rot, rest_rot, rest_head, heads, (upper, lower, end), to_armature(goal),
                           0.005 / scale_w)  # fmt: skip
            if short is not None:
                short[end] = missed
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
            loc = (to_armature(pelvis) - rest_head[body]) @ rest_rot[body]
        out[bone] = (pose_math.continuous(pose_math.matrix_to_quat(basis)), loc)
    return out


def fit_limbs(scene: bpy.types.Scene, bag, rec, player: int, arm: bpy.types.Object, bone_map: dict[str, str],
              facing: np.ndarray, to_frame) -> dict[str, float]:  # fmt: skip
    """After a fitted bake of `arm` (its keys in `bag`): where the rig itself puts each limb's first bone
    (evaluated at the player's hits and at both ends, ~15 ms each on a generated Rigify rig) against the
    rest-offset estimate `bone_channels` reached from, and the limbs' keys again from the corrected
    starts (offsets interpolated between those instants): at a hit the wrist is on the body's. Returns,
    per limb end, the fraction of samples the rig could not reach."""
    estimate: dict[str, np.ndarray] = {}
    bone_channels(rec, player, arm, bone_map, facing, True, estimate)
    if not estimate:
        return {}
    hits = [e["t"] for e in rec.events if e["kind"] == "hit" and e.get("player") == player]
    times = np.unique(np.clip([rec.time[0], *hits, rec.time[-1]], rec.time[0], rec.time[-1]))
    samples = np.searchsorted(rec.time, times).clip(0, rec.n_frames - 1)
    current = (scene.frame_current, scene.frame_subframe)
    arm.update_tag(refresh={"OBJECT", "DATA", "TIME"})  # the keys just written, evaluated
    bpy.context.view_layer.update()
    measured = {body: [] for body in estimate}
    try:
        for k in samples:
            frame = float(to_frame(rec.time[k]))
            scene.frame_set(int(np.floor(frame)), subframe=frame - np.floor(frame))
            for body in estimate:
                measured[body].append(np.array(arm.pose.bones[bone_map[body]].head) - estimate[body][k])
    finally:
        scene.frame_set(current[0], subframe=current[1])
    starts = {
        body: np.stack([np.interp(rec.time, rec.time[samples], np.array(m)[:, i]) for i in range(3)], axis=1)
        for body, m in measured.items()
    }
    short: dict[str, float] = {}
    channels = bone_channels(rec, player, arm, bone_map, facing, True, starts, short)
    limb_bodies = {b for chain in LIMBS for b in chain if chain[0] in starts}
    for body in limb_bodies:
        bone = bone_map[body]
        quats = channels[bone][0]
        for i in range(4):
            fc = bag.fcurves.find(f'pose.bones["{bone}"].rotation_quaternion', index=i)
            co = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
            fc.keyframe_points.foreach_get("co", co)
            co[1::2] = quats[:, i]
            fc.keyframe_points.foreach_set("co", co)
            fc.update()
    return short


LIMBS = (  # (upper, lower, end): the two-bone chains `reach` fits
    ("right_upper_arm", "right_lower_arm", "right_hand"),
    ("left_upper_arm", "left_lower_arm", "left_hand"),
    ("right_thigh", "right_shin", "right_foot"),
    ("left_thigh", "left_shin", "left_foot"),
)


def reach(arm_rot: dict, rest_rot: dict, rest_head: dict, heads: dict, chain: tuple[str, str, str],
          goal: np.ndarray, tolerance: float = 0.005) -> float:  # fmt: skip
    """Turn a limb's two bones (armature-space rotations `arm_rot`, in place) so that the end bone's head
    reaches `goal` (T, 3): the elbow (knee) stays in the plane the posed limb had, at the rig's own bone
    lengths (law of cosines); a goal out of reach gets the limb straight toward it. The end bone keeps its
    rotation (the hand's, the paddle's face). Returns the fraction of samples whose goal was out of reach
    by more than `tolerance` (armature units)."""
    upper, lower, end = chain
    seg1 = rest_rot[upper].T @ (rest_head[lower] - rest_head[upper])  # in the upper bone's frame
    seg2 = rest_rot[lower].T @ (rest_head[end] - rest_head[lower])
    l1, l2 = float(np.linalg.norm(seg1)), float(np.linalg.norm(seg2))
    start = heads[upper]
    elbow_now = start + arm_rot[upper] @ seg1
    to_goal = goal - start
    dist = np.linalg.norm(to_goal, axis=1)
    u = to_goal / np.maximum(dist, 1e-9)[:, None]
    d = np.clip(dist, abs(l1 - l2) + 1e-6, l1 + l2 - 1e-6)
    bend = elbow_now - start
    v = bend - np.sum(bend * u, axis=1)[:, None] * u  # toward the posed elbow, square to the reach
    v_len = np.linalg.norm(v, axis=1)
    v = v / np.maximum(v_len, 1e-9)[:, None]
    cos_a = np.clip((l1 * l1 + d * d - l2 * l2) / (2 * l1 * d), -1.0, 1.0)
    elbow = start + l1 * (cos_a[:, None] * u + np.sqrt(1 - cos_a * cos_a)[:, None] * v)
    turn1 = pose_math.swings(elbow_now - start, elbow - start)
    arm_rot[upper] = turn1 @ arm_rot[upper]
    wrist_dir = np.einsum("tij,tj->ti", turn1, arm_rot[lower] @ seg2)
    turn2 = pose_math.swings(wrist_dir, (start + d[:, None] * u) - elbow)
    arm_rot[lower] = turn2 @ turn1 @ arm_rot[lower]
    heads[lower] = elbow
    return float(np.mean(dist > l1 + l2 + tolerance))


def _leg_length(heads: dict[str, np.ndarray], side: str) -> float:
    thigh, shin, foot = (heads[f"{side}_{part}"] for part in ("thigh", "shin", "foot"))
    return float(np.linalg.norm(shin - thigh) + np.linalg.norm(foot - shin))


def floor_map(rec, player: int, arm: bpy.types.Object, bone_map: dict[str, str]):
    """The heights of a rig with other legs, as a map of the body's heights: z -> a_rig + k (z - a_sim),
    k the rig's leg length over the body's (hip to knee to ankle, rest pose; the mean of both legs), a_rig
    the rig's rest ankle height (the lower foot bone's head) and a_sim the body's ankle height standing
    in its first sample. Applied to the pelvis, the same joint angles put the rig's ankle at its rest
    height wherever the body's ankle is on the floor, and lift it k times as far where the body lifts a
    foot; applied to the ankles, it is where they go. Without both legs mapped: the identity."""
    legs = [f"{side}_{part}" for side in ("right", "left") for part in ("thigh", "shin", "foot")]
    if not all(b in bone_map for b in legs):
        return lambda z: np.asarray(z, float)
    idx = rig.body_index(rec.meta["players"][player]["body_names"])
    world = np.array(arm.matrix_world)
    rig_heads = {b: (world @ np.append(np.array(arm.data.bones[bone_map[b]].matrix_local)[:3, 3], 1.0))[:3]
                 for b in legs}  # fmt: skip
    sim_heads = rig.zero_pose(rec, player).heads
    k = sum(_leg_length(rig_heads, s) for s in ("right", "left")) / sum(
        _leg_length(sim_heads, s) for s in ("right", "left")
    )
    a_rig = min(float(rig_heads["right_foot"][2]), float(rig_heads["left_foot"][2]))
    a_sim = min(float(rec.body_pos[player, 0, idx[f]][2]) for f in ("right_foot", "left_foot"))
    return lambda z: a_rig + k * (np.asarray(z, float) - a_sim)


def bone_constants(rec, player: int, arm: bpy.types.Object, bone_map: dict[str, str], facing: np.ndarray):
    """Per mapped body the constant C of `bone_channels` (the bone's world rotation is the body's times C:
    C = B0^-1 S^-1 R_rest in world axes), and the bones' rest rotations and heads (armature space)."""
    idx = rig.body_index(rec.meta["players"][player]["body_names"])
    rot_w = _object_frame(arm)[0]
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
    constants = {body: facing.T @ swings[body].T @ rot_w @ rest_rot[body] for body in bone_map}
    return constants, rest_rot, rest_head


HAND_CONSTRAINT = "TT Hand"  # the Child Of that carries a paddle in a user rig's hand
BAKED_RIG = "tts_baked_player"  # on a user's rig the add-on baked: the player
RIG_SWITCHES_PROP = "tts_switches"  # on it: the switch values it had before (JSON {bone: {prop: value}})


def release_rig(arm: bpy.types.Object) -> None:
    """Give a user's rig back what the add-on took when it baked onto it: its own Action (or none) in
    place of the bake's, and its IK/FK and follow switches as they were."""
    anim = arm.animation_data
    keys.clear_bake(arm)
    if anim is not None and BAKED_RIG in arm:
        if anim.action is not None:
            anim.action.use_fake_user = True  # edits made over the bake: kept in the file, not in use
        previous = bpy.data.actions.get(arm.get("tts_previous_action", ""))
        anim.action = previous
        anim.action_blend_type = "REPLACE"
        if keys.SLOTTED and previous is not None and previous.slots and anim.action_slot is None:
            anim.action_slot = previous.slots[0]
    for bone, values in json.loads(arm.get(RIG_SWITCHES_PROP, "{}")).items():
        if bone in arm.pose.bones:
            for prop, value in values.items():
                arm.pose.bones[bone][prop] = value
    for key in (BAKED_RIG, RIG_SWITCHES_PROP, "tts_previous_action"):
        if key in arm:
            del arm[key]


def grip(rec, player: int) -> tuple[np.ndarray, np.ndarray]:
    """The paddle in the playing hand's frame, as the simulation holds it (rotation, translation): the
    blade is fixed in the hand, so the first sample gives it."""
    idx = rig.body_index(rec.meta["players"][player]["body_names"])
    hand = idx[f"{rec.meta['players'][player]['handedness']}_hand"]
    r_h = pose_math.quat_to_matrix(rec.body_quat[player, 0, hand])
    r_p = pose_math.quat_to_matrix(rec.paddle_quat[player, 0])
    return r_h.T @ r_p, r_h.T @ (rec.paddle_pos[player, 0] - rec.body_pos[player, 0, hand])


def carry_paddle(paddle: bpy.types.Object, arm: bpy.types.Object, bone: str, rot: np.ndarray,
                 offset: np.ndarray) -> None:  # fmt: skip
    """Put `paddle` in the hand bone `bone` of `arm` (a Child Of without scale), `rot` and `offset` its
    pose in the bone's frame (world units): it then stays in that rig's hand whatever the rig's size."""
    con = paddle.constraints.get(HAND_CONSTRAINT) or paddle.constraints.new("CHILD_OF")
    con.name = HAND_CONSTRAINT
    con.target, con.subtarget = arm, bone
    con.use_scale_x = con.use_scale_y = con.use_scale_z = False
    con.inverse_matrix = Matrix.Identity(4)
    keys.clear_bake(paddle)  # the world keys of an earlier bake
    paddle.rotation_mode = "QUATERNION"
    paddle.location = offset.tolist()
    paddle.rotation_quaternion = pose_math.matrix_to_quat(rot).tolist()


def release_paddle(paddle: bpy.types.Object) -> None:
    """Undo `carry_paddle` (the paddle keyed in world space again)."""
    con = paddle.constraints.get(HAND_CONSTRAINT)
    if con is not None:
        paddle.constraints.remove(con)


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
        if e["kind"] == "hit" and (e.get("played") or e.get("skill")):
            name += f" {e.get('played') or e['skill']}"  # the stroke played (the one asked for may differ)
        if e["kind"] == "hit" and e.get("target"):
            name += f" -> ({e['target'][0]:.2f}, {e['target'][1]:.2f})"  # the strategy's landing target
        if e["kind"] == "point":
            name += f" P{e['winner']} {e['score'][0]}-{e['score'][1]}"
        frame = int(round(float(to_frame(e["t"]))))
        scene.timeline_markers.new(name, frame=frame)
        made.append([name, frame])
    scene[MARKERS_PROP] = json.dumps(made)


TRAIL_BALLS = 6  # the ball's trail: this many smaller balls behind it
TRAIL_STEP_S = 1.0 / 120.0  # each this much later on the ball's path than the one before


def trail_keys(rec, t: np.ndarray, pos: np.ndarray, lag_s: float) -> np.ndarray:
    """Where a trail ball is at key times `t`: on the ball's keyed path (`pos` at `t`) `lag_s` earlier, but
    never before its point began (at a cut the trail starts again on the ball, not across the jump)."""
    begins = rec.time[point_starts(rec)]
    first = begins[np.searchsorted(begins, t + 1e-9, side="right") - 1]
    back = np.maximum(t - lag_s, first)
    return np.column_stack([np.interp(back, t, pos[:, i]) for i in range(3)])


def point_starts(rec) -> list[int]:
    """The sample at which each point begins: 0, then for each later serve the first sample of the ball
    held still in the server's hand before it. The simulation puts the players back at their ready
    stance on that sample (the jump a strip must not contain); where a recording holds no ball still
    before a serve, `between_points_s` after the event that ended the point before it."""
    after = float(rec.meta.get("settings", {}).get("between_points_s", 0.0))
    starts, ended = [0], None
    for e in rec.events:
        if e["kind"] in ("point", "let", "void"):
            ended = float(e["t"])
        elif e["kind"] == "serve" and ended is not None:
            k = int(np.searchsorted(rec.time, float(e["t"]) - 1e-6))
            if k >= rec.n_frames:
                break
            held = k
            while held > starts[-1] + 1 and np.allclose(rec.ball_pos[held - 1], rec.ball_pos[k], atol=1e-9):
                held -= 1
            if held == k:  # no held ball: the old rule
                held = int(np.searchsorted(rec.time, ended + after - 1e-9))
            if starts[-1] < held < rec.n_frames:
                starts.append(held)
            ended = None
    return starts


STRIP_END_FRAMES = 0.01  # a strip with a point after it ends this much before its own last key


def point_segments(rec, to_frame) -> list[tuple[float, float]]:
    """The frames of each point (first, last), for a strip each: from its first sample (`point_starts`) to
    the sample before the next point's; the last runs to the recording's end. Between two strips (one
    sample interval) the earlier one holds, so no strip interpolates across the players' jump back to
    their ready stance."""
    starts = point_starts(rec)
    ends = [s - 1 for s in starts[1:]] + [rec.n_frames - 1]
    out = [
        (float(to_frame(rec.time[a])), float(to_frame(rec.time[b])))
        for a, b in zip(starts, ends, strict=True)
    ]
    # Evaluated at exactly its end, a strip with a gap after it showed a generated Rigify rig in the pose past
    # its last key (the jump; tests/addon/test_rigify.py); ended STRIP_END_FRAMES sooner it shows the
    # point's own, and its hold over the gap moves nothing.
    return [(a, b - STRIP_END_FRAMES if k + 1 < len(out) else b) for k, (a, b) in enumerate(out)]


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
    ball_scale: float = 1.0,
    ball_trail: bool = False,
) -> BakeResult:
    """Bake `rec` into the scene: the add-on's own objects (made when missing) and any user rigs given.

    Only the `parts` named are baked; the others are left as they are (an earlier bake of them stays).
    `fps` (when given) becomes the scene's frame rate. Nothing changes when the frame range is invalid.
    `ball_scale` draws the ball that much larger than life; `ball_trail` gives it a trail (`trail_keys`).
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
    radius = float(arena["ball"]["radius_m"])
    ball = scene_parts.ball(scene, radius) if "ball" in parts else None
    targets: list[bpy.types.Object] = [ball] if ball else []
    trail: list[bpy.types.Object] = []
    if ball is not None:
        ghosts = [o for o in scene_parts.owned(scene) if o[scene_parts.ROLE].startswith("ball_trail_")]
        old_trail = keys.previous_bake_actions(ghosts)
        trail = scene_parts.ball_trail(scene, radius, TRAIL_BALLS if ball_trail else 0)
        keys.remove_unused(old_trail - keys.previous_bake_actions(trail))
        targets += trail
    paddles = (
        [scene_parts.paddle(scene, p, arena["paddle"]) for p in range(rec.n_players)]
        if "paddles" in parts
        else []
    )
    targets += paddles
    rigs: dict[int, tuple[bpy.types.Object, dict[str, str], np.ndarray]] = {}
    switches: dict[int, dict[str, dict[str, float]]] = {}  # per player: rig controls held (rig.SWITCHES)
    carriers: dict[int, tuple] = {}  # per player on a user rig: its paddle carried by the hand bone
    user_rigs: set[int] = set()  # players whose user rig is fitted to the body (`bone_channels`)
    warnings: list[str] = []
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
            keys.keep_user_action(arm, first=BAKED_RIG not in arm)
            # Its switches as the user had them, for `release_rig`: each the first time the add-on sets it.
            saved = json.loads(arm.get(RIG_SWITCHES_PROP, "{}"))
            for b, values in rig.SWITCHES.get(target.bone_map, {}).items():
                if b in arm.pose.bones:
                    for k in values:
                        if k in arm.pose.bones[b] and k not in saved.get(b, {}):
                            saved.setdefault(b, {})[k] = float(arm.pose.bones[b][k])
            arm[RIG_SWITCHES_PROP] = json.dumps(saved)
            arm[BAKED_RIG] = p
            if target.fit:
                user_rigs.add(p)
            warnings += _rig_warnings(p, arm, bone_map, float(info["height_m"]), target.fit)
            if not target.custom_map:
                switches[p] = {  # only the switches this rig has (a property is never added to a bone)
                    b: {k: x for k, x in v.items() if k in arm.pose.bones[b]}
                    for b, v in rig.SWITCHES.get(target.bone_map, {}).items()
                    if b in arm.pose.bones
                }
            hand = f"{info['handedness']}_hand"
            if hand in bone_map:
                rot, offset = grip(rec, p)
                constant = bone_constants(rec, p, arm, bone_map, facing)[0][hand]
                carriers[p] = (arm, bone_map[hand], constant.T @ rot, constant.T @ offset)
        else:
            arm = _builtin_rig(scene, rec, p)
            bone_map = dict(rig.BONE_MAPS["BUILTIN"])
            facing = rig.zero_pose(rec, p).facing
        rigs[p] = (arm, bone_map, facing)
        targets.append(arm)
    if "players" in parts:  # user rigs baked before that no player is baked onto now
        for obj in scene.objects:
            if obj.type == "ARMATURE" and BAKED_RIG in obj and all(r[0] != obj for r in rigs.values()):
                release_rig(obj)
    scores = [o for o in scene_parts.owned(scene) if o.get(scene_parts.ROLE, "").startswith("score_")]
    old_actions = keys.previous_bake_actions(targets + (scores if "score" in parts else []))

    writer = keys.ActionWriter("TT Bake", point_segments(rec, to_frame))
    if ball is not None:
        bag = writer.bind(ball)
        t, pos, quat = ball_keys(rec, MIN_KEY_GAP_FRAMES / fps)
        writer.curves(bag, "location", to_frame(t), pos, group="Ball")
        writer.curves(bag, "rotation_quaternion", to_frame(t), quat, group="Ball")
        ball.scale = (ball_scale,) * 3
        for j, ghost in enumerate(trail, start=1):
            ghost.scale = (ball_scale * (1.0 - j / (TRAIL_BALLS + 2)),) * 3  # smaller further back
            bag = writer.bind(ghost)
            writer.curves(
                bag, "location", to_frame(t), trail_keys(rec, t, pos, j * TRAIL_STEP_S), group="Trail"
            )
    for p, obj in enumerate(paddles):
        carrier = carriers.get(p)
        if carrier is not None:  # in a user rig's hand: no world keys
            carry_paddle(obj, *carrier)
            continue
        release_paddle(obj)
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
        fit = p in user_rigs  # the built-in rig is the body itself
        for bone, (quats, loc) in bone_channels(rec, p, arm, bone_map, facing, fit).items():
            path = f'pose.bones["{bone}"]'
            writer.curves(bag, f"{path}.rotation_quaternion", frames, quats, group=bone)
            if loc is not None:
                writer.curves(bag, f"{path}.location", frames, loc, group=bone)
        for bone, props in switches.get(p, {}).items():
            for prop, value in props.items():  # held over the whole bake (and set now)
                arm.pose.bones[bone][prop] = value
                writer.curves(bag, f'pose.bones["{bone}"]["{prop}"]', frames[[0, -1]], np.full(2, value),
                              "CONSTANT", group=bone)  # fmt: skip
        if fit:
            writer.place(arm)  # the limbs are fitted on the evaluated rig
            short = fit_limbs(scene, bag, rec, p, arm, bone_map, facing, to_frame)
            far = {end: f for end, f in short.items() if f > 0.01}
            if far:
                warnings.append(
                    f"player {p}: {arm.name!r} cannot reach the simulated body's "
                    + ", ".join(
                        f"{end.replace('_', ' ')} in {100 * f:.0f} % of samples" for end, f in far.items()
                    )
                    + " (its limbs are shorter): use Height from Rig, then Simulate again"
                )
    if "score" in parts:
        if rec.meta.get("settings", {}).get("mode") == "rally":  # cooperative rallies keep no score
            for obj in scene_parts.owned(scene):
                if obj[scene_parts.ROLE].startswith("score_"):
                    scene_parts.remove_object(obj)
        else:
            _bake_score(scene, writer, rec, to_frame)
    if "markers" in parts:
        _bake_markers(scene, rec, to_frame)
    writer.place_all()
    keys.remove_unused(old_actions)
    writer.discard_if_empty()  # only markers baked: no keys, no Action
    if set_frame_range:
        scene.frame_start, scene.frame_end = first, last
    scene["tts_fps"] = fps
    return BakeResult(
        writer.action,
        first,
        last,
        writer.n_keys,
        time.perf_counter() - t_start,
        [o.name for o in targets],
        warnings,
    )


HEIGHT_TOLERANCE = 0.04  # a rig this much taller or shorter than the simulated body gets a warning


def _rig_warnings(player: int, arm: bpy.types.Object, bone_map: dict[str, str], body_height_m: float,
                  fit: bool) -> list[str]:  # fmt: skip
    """What a user rig's bake will not do well: bodies its map leaves out (they keep their rest pose),
    and unfitted, a rig of another height than the simulated body (its hands then miss the ball the body
    hit; fitted, its limbs reach the body's hands and feet, and a rig too short to reach them is warned
    of after the fit)."""
    out = []
    left_out = [b for b in rig.BODY_NAMES if b not in bone_map]
    if left_out:
        out.append(f"player {player}: the bone map leaves out {', '.join(left_out)} (they stay at rest)")
    height = rig.rig_height(arm)
    if not fit and abs(height - body_height_m) > HEIGHT_TOLERANCE * body_height_m:
        out.append(
            f"player {player}: {arm.name!r} is {height:.2f} m tall and the simulated player {body_height_m:.2f} m: "
            "unfitted, its hands miss the simulated ball; turn on Fit to rig, or use Height from Rig and Simulate again"
        )
    return out
