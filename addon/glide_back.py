"""Back to the ready stance between points without a cut: a copy of a recording in which each player glides
from where the point left it to where the next point starts it, instead of jumping there in one sample.

What it is, honestly: over the last part of the dead time before each point (as long as the way back takes
at WALK_SPEED_MPS, at least MIN_GLIDE_S, at most the dead time from AFTER_RALLY_S after the rally's end;
the simulation leaves 1 s between points, so a long way back is covered faster than a walk), every
body's world rotation eases (smoothstep, normalised lerp) from the recorded one to the next point's first,
the pelvis moves in a straight line, and the other bodies follow by the body's own fixed offsets; the
paddle stays in the hand (the simulation's grip). The feet slide: no steps are animated. The ball is left
as recorded (it still appears in the server's hand at the next point's first sample).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import bake, framing, pose_math, rig

WALK_SPEED_MPS = 1.2  # an unhurried walk back
MIN_GLIDE_S = 0.5  # a short way back still takes this long
AFTER_RALLY_S = 0.15  # the glide waits this long after the rally ends (the follow-through)


def _nlerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Normalised lerp, the short way, from q0 (..., 4) to q1 (4,) or (..., 4) by weights w (...)."""
    q1 = np.broadcast_to(q1, q0.shape)
    q1 = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -q1, q1)
    q = (1 - w[..., None]) * q0 + w[..., None] * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def glide_windows(rec) -> list[tuple[int, int]]:
    """Per point after the first: the samples (first, last) of its glide, the last one the sample before the
    next point's first (`bake.point_starts`)."""
    out = []
    ends = framing.rally_ends(rec)
    for r in bake.point_starts(rec)[1:]:
        before = [e for e in ends if e < rec.time[r]]
        free = (before[-1] if before else rec.time[0]) + AFTER_RALLY_S
        roots = [_root(rec, p) for p in range(rec.n_players)]
        way = max(float(np.linalg.norm(root[r] - root[r - 1])) for root in roots)
        length = min(max(way / WALK_SPEED_MPS, MIN_GLIDE_S), float(rec.time[r - 1] - free))
        if length <= 0:
            continue
        first = int(np.searchsorted(rec.time, rec.time[r - 1] - length))
        if first < r - 1:
            out.append((first, r - 1))
    return out


def _root(rec, player: int) -> np.ndarray:
    info = rec.meta["players"][player]
    if info["body_names"]:
        return rec.body_pos[player, :, info["body_names"].index("pelvis")]
    return rec.paddle_pos[player]


def glide_back(rec):
    """The recording with each player's jump back to the ready stance replaced by a glide (see the module)."""
    body_pos, body_quat = rec.body_pos.copy(), rec.body_quat.copy()
    paddle_pos, paddle_quat = rec.paddle_pos.copy(), rec.paddle_quat.copy()
    for first, last in glide_windows(rec):
        r = last + 1  # the next point's first sample: where the glide arrives
        u = (rec.time[first:r] - rec.time[first]) / (rec.time[last] - rec.time[first])
        w = u * u * (3 - 2 * u)  # smoothstep: leaves and arrives at rest
        span = slice(first, r)
        for p, info in enumerate(rec.meta["players"]):
            names = info["body_names"]
            if not names:
                paddle_pos[p, span] += w[:, None] * (rec.paddle_pos[p, r] - rec.paddle_pos[p, span])
                paddle_quat[p, span] = _nlerp(rec.paddle_quat[p, span], rec.paddle_quat[p, r], w)
                continue
            idx = rig.body_index(names)
            if not set(rig.BODY_NAMES) <= set(idx):  # not the humanoid's bodies: each eased on its own
                body_quat[p, span, : len(names)] = _nlerp(
                    rec.body_quat[p, span, : len(names)], rec.body_quat[p, r, : len(names)], w[:, None]
                )
                body_pos[p, span] += w[:, None, None] * (rec.body_pos[p, r] - rec.body_pos[p, span])
                paddle_pos[p, span] += w[:, None] * (rec.paddle_pos[p, r] - rec.paddle_pos[p, span])
                paddle_quat[p, span] = _nlerp(rec.paddle_quat[p, span], rec.paddle_quat[p, r], w)
                continue
            quat = _nlerp(rec.body_quat[p, span, : len(names)], rec.body_quat[p, r, : len(names)], w[:, None])
            body_quat[p, span, : len(names)] = quat
            rot = pose_math.quat_to_matrix(quat)
            ready_rot = pose_math.quat_to_matrix(rec.body_quat[p, r])
            ready = rec.body_pos[p, r]
            pelvis = idx["pelvis"]
            body_pos[p, span, pelvis] += w[:, None] * (ready[pelvis] - rec.body_pos[p, span, pelvis])
            for body in rig.BODY_NAMES[1:]:  # parents first: each carried by its parent at its fixed offset
                b, parent = idx[body], idx[rig.PARENTS[body]]
                offset = ready_rot[parent].T @ (ready[b] - ready[parent])
                body_pos[p, span, b] = body_pos[p, span, parent] + rot[:, parent] @ offset
            hand = idx[f"{info['handedness']}_hand"]
            grip_rot = ready_rot[hand].T @ pose_math.quat_to_matrix(rec.paddle_quat[p, r])
            grip_at = ready_rot[hand].T @ (rec.paddle_pos[p, r] - ready[hand])
            paddle_pos[p, span] = body_pos[p, span, hand] + rot[:, hand] @ grip_at
            paddle_quat[p, span] = pose_math.continuous(pose_math.matrix_to_quat(rot[:, hand] @ grip_rot))
    return dataclasses.replace(
        rec, body_pos=body_pos, body_quat=body_quat, paddle_pos=paddle_pos, paddle_quat=paddle_quat
    )
