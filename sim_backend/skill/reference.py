"""References for the humanoid's tracking policy: stroke clips placed on the floor, chained and blended.

Training (training/imitation/env.py) and the runtime players (sim_backend.skill.controller) build the
reference, and the policy's observation of it, with the same code: what the policy sees in a match is
what it saw in training.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np

from sim_backend.skill import observations as obs_lib
from sim_backend.skill.bundle import BundleError, Segment, Spec
from sim_backend.skill.catalog import SKILLS
from sim_backend.skill.clip_format import paddle_normal
from sim_backend.skill.motion_clip import MotionClip, load_clip
from sim_backend.world.body_world import build_body_world
from sim_backend.world.humanoid import NUM_ACTUATED_DOF, PlayerConfig, mirror_action_map

REPO = Path(__file__).resolve().parents[2]
DEFAULT_MOTIONS = REPO / "presets" / "motions"

# The observation the tracking policy was trained on (training/imitation/env.py OBS_SPEC, plus z).
TRACKER_OBS = Spec(
    (
        Segment("body", obs_lib.HUMANOID_BODY_SIZE),
        Segment("reference_hinges_minus_current", NUM_ACTUATED_DOF),
        Segment("reference_root_offset", 3),
        Segment("clip_phase", 2),
    )
)


def clip_velocities(model: mujoco.MjModel, adr: slice, vadr: slice, clip: MotionClip) -> np.ndarray:
    """Per-frame qvel of one player from its clip's qpos (forward differences, the last repeated)."""
    qvel = np.zeros((clip.n_frames, vadr.stop - vadr.start))
    full0, full1 = np.zeros(model.nq), np.zeros(model.nq)
    v = np.zeros(model.nv)
    for t in range(clip.n_frames - 1):
        full0[adr], full1[adr] = clip.qpos[t], clip.qpos[t + 1]
        mujoco.mj_differentiatePos(model, v, 1.0 / clip.fps, full0, full1)
        qvel[t] = v[vadr]
    qvel[-1] = qvel[-2]
    return qvel


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class Stroke:
    """One reference clip of the library with what ball control needs to know of it."""

    clip: MotionClip
    qvel: np.ndarray  # (T, 37)
    contact_s: float
    contact_pos: np.ndarray  # paddle at contact, clip frame
    contact_normal: np.ndarray  # forehand-face normal at contact, clip frame
    contact_vel: np.ndarray  # paddle velocity at contact, clip frame

    @staticmethod
    def from_clip(clip: MotionClip, model: mujoco.MjModel, adr: slice, vadr: slice) -> Stroke:
        """The stroke of `clip` (footwork: a contact at time 0 with zero vectors), qvel by `clip_velocities`."""
        qvel = clip_velocities(model, adr, vadr, clip)
        f = clip.contact_frame
        if f < 0:
            return Stroke(clip, qvel, 0.0, np.zeros(3), np.zeros(3), np.zeros(3))
        return Stroke(
            clip,
            qvel,
            f / clip.fps,
            np.asarray(clip.paddle_pos[f], float),
            paddle_normal(np.asarray(clip.paddle_quat[f], float)),
            np.asarray(clip.paddle_vel[f], float),
        )


def adapt_stroke(
    stroke: Stroke, config: PlayerConfig, model: mujoco.MjModel, adr: slice, vadr: slice
) -> Stroke:
    """`stroke` (of a right-handed reference-height player) for `config`: mirrored in the x-z plane for a
    left-hander (hinges through humanoid.mirror_action_map), and scaled about the stance for another height.

    Positions scale with height about the clip's first root position on the floor (timing is kept, so
    speeds scale too); the body scales the same way (humanoid.py), so joint angles carry over.
    """
    clip = stroke.clip
    q = clip.qpos.copy()
    f = config.height_m / clip.config.height_m
    x0 = q[0, 0]
    m = np.array([1.0, -1.0, 1.0]) if config.handedness != clip.config.handedness else np.ones(3)

    def place(p: np.ndarray) -> np.ndarray:  # a point of the clip's frame
        out = np.asarray(p, float) * m
        return np.array([x0 + f * (out[0] - x0), f * out[1], f * out[2]])

    q[:, 0] = x0 + f * (q[:, 0] - x0)
    q[:, 1:3] = f * q[:, 1:3]
    if m[1] < 0:
        q[:, 1] = -q[:, 1]
        q[:, 4] = -q[:, 4]  # a reflection in the x-z plane: (w, x, y, z) -> (w, -x, y, -z)
        q[:, 6] = -q[:, 6]
        perm, sign = mirror_action_map(config)
        q[:, 7:] = sign * clip.qpos[:, 7:][:, perm]
    adapted = replace(
        clip, qpos=q, meta={**clip.meta, "handedness": config.handedness, "height_m": config.height_m}
    )
    base = Stroke.from_clip(adapted, model, adr, vadr)
    if clip.contact_frame < 0:
        return base
    return Stroke(
        adapted,
        base.qvel,
        stroke.contact_s,
        place(stroke.contact_pos),
        stroke.contact_normal * m,
        f * stroke.contact_vel * m,
    )


def time_scaled(stroke: Stroke, speed: float) -> Stroke:
    """`stroke` played `speed` times faster (its clip's fps and velocities scaled)."""
    clip = replace(stroke.clip, fps=stroke.clip.fps * speed)
    return Stroke(clip, stroke.qvel * speed, stroke.contact_s / speed, stroke.contact_pos, stroke.contact_normal,
                  stroke.contact_vel * speed)  # fmt: skip


class StrokeLibrary:
    """The stroke clips of one player configuration, by skill (presets/motions)."""

    def __init__(
        self,
        strokes: dict[str, list[Stroke]],
        ready: Stroke,
        config: PlayerConfig,
        footwork: dict[str, Stroke] | None = None,
    ) -> None:
        self.strokes = strokes
        self.ready = ready
        self.config = config
        self.footwork = footwork or {}

    @staticmethod
    def load(directory: str | Path = DEFAULT_MOTIONS, config: PlayerConfig = PlayerConfig(),
             complete: bool = True) -> StrokeLibrary:  # fmt: skip
        """The library of `directory`; with `complete` False a skill may have no strokes (the ready clip
        is always needed)."""
        directory = Path(directory)
        manifest_path = directory / "manifest.json"
        try:
            manifest = json.loads(manifest_path.read_text())
            entries = manifest["clips"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise BundleError(f"{manifest_path}: not a readable motion library manifest ({e})") from None
        world = build_body_world([config])
        p = world.players[0]
        adr, vadr = slice(p.root_qpos.start, p.joint_qpos.stop), slice(p.root_qvel.start, p.joint_qvel.stop)
        strokes: dict[str, list[Stroke]] = {s: [] for s in SKILLS}
        footwork: dict[str, Stroke] = {}
        ready = None
        source = None
        for entry in entries:
            clip = load_clip(directory / entry["file"])
            if source is None:
                source = clip.config
                src_world = build_body_world([source])
                sp = src_world.players[0]
                src_adr = slice(sp.root_qpos.start, sp.joint_qpos.stop)
                src_vadr = slice(sp.root_qvel.start, sp.joint_qvel.stop)
            if clip.config != source:
                raise BundleError(
                    f"{directory}: clips of different players ({source} and {clip.config}) in one library"
                )
            stroke = Stroke.from_clip(clip, src_world.model, src_adr, src_vadr)
            if clip.config != config:
                stroke = adapt_stroke(stroke, config, world.model, adr, vadr)
            if clip.contact_frame >= 0:
                strokes[clip.skill].append(stroke)
            elif clip.skill == "ready":
                ready = stroke
            else:
                footwork[clip.skill] = stroke
        missing = [s for s, v in strokes.items() if not v] if complete else []
        if missing or ready is None:
            raise BundleError(f"{directory}: the stroke library lacks {missing or ['the ready clip']}")
        return StrokeLibrary(strokes, ready, config, footwork)


@dataclass(eq=False)
class Placement:
    """A stroke placed in the world: clip time 0 at `t0_s`, rotated by `yaw` about z, then shifted by `shift`."""

    stroke: Stroke
    t0_s: float
    yaw: float
    shift: np.ndarray  # (3,), z = 0

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, float]:
        """Reference qpos (38), qvel (37) and phase in [0, 1] at world time `t_s` (held after the clip's end)."""
        clip = self.stroke.clip
        u = max(0.0, t_s - self.t0_s) * clip.fps
        f0 = min(int(u), clip.n_frames - 1)
        f1 = min(f0 + 1, clip.n_frames - 1)
        w = min(u - f0, 1.0) if f1 > f0 else 0.0
        q = (1 - w) * clip.qpos[f0] + w * clip.qpos[f1]
        q[3:7] /= np.linalg.norm(q[3:7])
        v = self.stroke.qvel[f0].copy() if f0 < clip.n_frames - 1 else np.zeros(37)
        rot = rot_z(self.yaw)
        q[0:3] = rot @ q[0:3] + self.shift
        q[3:7] = _quat_mul(_yaw_quat(self.yaw), q[3:7])
        v[0:3] = rot @ v[0:3]  # the free joint's angular velocity is in its local frame: unchanged
        return q, v, (f0 + w) / max(clip.n_frames - 1, 1)

    def world_point(self, p_clip: np.ndarray) -> np.ndarray:
        return rot_z(self.yaw) @ p_clip + self.shift

    @staticmethod
    def at_contact(stroke: Stroke, t_contact_s: float, contact_world: np.ndarray, yaw: float) -> Placement:
        """`stroke` rotated by `yaw` and shifted on the floor so that its paddle meets `contact_world`
        (in x and y; the clip keeps its contact height) at `t_contact_s`."""
        shift = np.asarray(contact_world, float) - rot_z(yaw) @ stroke.contact_pos
        shift[2] = 0.0
        return Placement(stroke, t_contact_s - stroke.contact_s, yaw, shift)


class Reference:
    """The reference of one player: the current placed stroke, blended in from the previous one."""

    def __init__(self, first: Placement, min_blend_s: float = 0.25, move_speed_mps: float = 1.0) -> None:
        self.current = first
        self.previous: Placement | None = None
        self.min_blend_s = min_blend_s
        self.move_speed_mps = move_speed_mps
        self.blend_s = min_blend_s

    def play(self, segment: Placement, now_s: float | None = None) -> None:
        """Blend from the present reference into `segment` from its start (or `now_s`, if later), over
        at least `min_blend_s` and long enough that the root moves at `move_speed_mps` on average."""
        start = segment.t0_s if now_s is None else max(segment.t0_s, now_s)
        before, _, _ = self.sample(start)
        self.previous, self.current = self.current, segment
        after, _, _ = segment.sample(start)
        distance = float(np.linalg.norm(after[0:2] - before[0:2]))
        self.blend_start_s = start
        self.blend_s = max(self.min_blend_s, distance / self.move_speed_mps)

    def cancel_pending(self, now_s: float) -> None:
        """Drop a segment whose blend has not begun by `now_s` (a replan replaces it)."""
        if self.previous is not None and now_s < self.blend_start_s:
            self.current, self.previous = self.previous, None

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, float]:
        q, v, phase = self.current.sample(t_s)
        if self.previous is None or t_s >= self.blend_start_s + self.blend_s:
            return q, v, phase
        qp, vp, _ = self.previous.sample(t_s)
        a = min(max((t_s - self.blend_start_s) / self.blend_s, 0.0), 1.0)
        w = a * a * (3 - 2 * a)
        if np.dot(qp[3:7], q[3:7]) < 0:
            qp[3:7] = -qp[3:7]
        out = (1 - w) * qp + w * q
        out[3:7] /= np.linalg.norm(out[3:7])
        return out, (1 - w) * vp + w * v, phase


def footwork_before(
    footwork: dict[str, Stroke],
    ref: Reference,
    seg: Placement,
    body_xy: np.ndarray,
    now_s: float,
    facing_yaw: float,
    min_m: float = 0.15,
    overlap_s: float = 0.2,
    max_speed: float = 1.8,
) -> Placement | None:
    """A side step from `footwork` (shuffle, or crossover for moves over 0.6 m), sped up to end by the
    start of `seg` (at most `max_speed` times faster than captured, running up to `overlap_s` into
    `seg`'s ready phase), placed to start where the body stands, when `seg` starts more than `min_m`
    to the side of `body_xy`; None when none fits or `ref` is already stepping. The runtime players
    (sim_backend.skill.controller) and the tracker's sequence training (training.imitation.env) both
    play it."""
    rot = rot_z(facing_yaw)
    start_root = seg.sample(seg.t0_s)[0][0:3]
    d = rot.T @ np.array([start_root[0] - body_xy[0], start_root[1] - body_xy[1], 0.0])
    if abs(d[1]) < min_m or ref.current.stroke.clip.skill in footwork:
        return None
    side = "left" if d[1] > 0 else "right"
    time_left = seg.t0_s + overlap_s - now_s
    for name in (f"crossover_{side}", f"shuffle_{side}") if abs(d[1]) > 0.6 else (f"shuffle_{side}",):
        stroke = footwork.get(name)
        if stroke is None or time_left <= 0:
            continue
        # Only the stepping part (first to last foot-contact change, a few frames either side).
        changes = np.nonzero(np.any(np.diff(stroke.clip.foot_contact.astype(int), axis=0), axis=1))[0]
        if len(changes) == 0:
            continue
        first = max(int(changes[0]) - 3, 0)
        last = min(int(changes[-1]) + 4, stroke.clip.n_frames - 1)
        speed = max(1.0, (last - first) / stroke.clip.fps / time_left)
        if speed > max_speed:
            continue
        fast = time_scaled(stroke, speed)
        shift = np.array([body_xy[0], body_xy[1], 0.0]) - rot @ fast.clip.qpos[first, 0:3]
        shift[2] = 0.0
        return Placement(fast, now_s - first / fast.clip.fps, facing_yaw, shift)
    return None


class ReferenceKinematics:
    """Forward kinematics of reference poses: body positions and the paddle site (one scratch MjData)."""

    def __init__(self, config: PlayerConfig) -> None:
        world = build_body_world([config])
        self.model = world.model
        self.data = mujoco.MjData(self.model)
        self.p = world.players[0]
        self.adr = slice(self.p.root_qpos.start, self.p.joint_qpos.stop)

    def __call__(self, qpos: np.ndarray, bodies: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """(len(bodies), 3) positions of the BODY_NAMES indices `bodies`, and the paddle's (3,), for qpos (38,)."""
        self.data.qpos[self.adr] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.xpos[self.p.body_ids[list(bodies)]].copy(), self.data.site_xpos[
            self.p.paddle_site_id
        ].copy()


def tracker_observation(
    root_qpos: np.ndarray, root_qvel: np.ndarray, hinges: np.ndarray, hinge_vel: np.ndarray,
    paddle_pos: np.ndarray, paddle_quat: np.ndarray, paddle_vel: np.ndarray,
    ref_qpos: np.ndarray, phase: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """(n, TRACKER_OBS.size) float32: the body, the next reference pose relative to it, and the clip phase."""
    body, heading, root = obs_lib.humanoid_body(
        root_qpos, root_qvel, hinges, hinge_vel, paddle_pos, paddle_quat, paddle_vel
    )
    offset = np.einsum("nij,nj->ni", heading, ref_qpos[:, 0:3] - root)
    obs = np.concatenate(
        [
            body,
            ref_qpos[:, 7:] - hinges,
            offset,
            np.stack([np.sin(2 * np.pi * phase), np.cos(2 * np.pi * phase)], 1),
        ],
        axis=1,
    )
    return np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)
