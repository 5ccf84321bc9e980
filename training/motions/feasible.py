"""The feasible stroke library: every clip replayed by the whole-body controller and recorded (a dynamic
filter), and the inverse-dynamics gate it must pass.

For each clip of presets/motions (the smash's from its re-authored template, `WHOLE_BODY_SMASH`: no
authored smash stands; beside them each other skill's reaching variations, `reach_template`), fastest pace
first, the body (motor actuators, the QP at
`TORQUE_FRACTION` of its torque limits, no external force) plays it in place from its first frame, then
holds its last frame for `SETTLE_S`. The first pace at which the body stands, every step is solved
within those limits, the feet stay within `MAX_SLIDE_M` and the body is at rest at the end is kept, and
what the body did (its qpos at every 240 Hz step) becomes the clip: resampled at the clip's frame rate
with the contact on a frame, both feet planted throughout (footwork is the footstep layer's job). The push
clips are played `PUSH_BACK_M` further from the table: authored, their thighs are inside its edge.

The gate (`inverse_dynamics_gap`) asks, frame by frame, what wrench on the floating base the clip's
motion needs (MuJoCo's inverse dynamics with the clip's finite-difference accelerations) and how much of
it friction-pyramid forces at the planted soles' corners cannot supply, with the joint torques within
`TORQUE_FRACTION` of their limits. `python -m training.motions feasible` builds and gates the library;
docs/motions.md has the table.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from importlib.metadata import version
from pathlib import Path

import daqp
import mujoco
import numpy as np

from sim_backend.io.atomic import atomic_write
from sim_backend.skill.motion_clip import FORMAT_VERSION, MotionClip, load_clip, save_clip
from sim_backend.skill.reference import DEFAULT_MOTIONS
from sim_backend.wbc.clip_play import ClipResult, play_clip
from sim_backend.wbc.qp import InverseDynamicsQP, QPConfig
from sim_backend.wbc.stance import FEASIBLE_GENERATOR, FEASIBLE_MOTIONS, REACH_MARK
from sim_backend.wbc.track import ClipKinematics, ClipTrack
from sim_backend.world.body_world import build_body_world
from sim_backend.world.dimensions import GRAVITY_MPS2
from sim_backend.world.humanoid import PlayerConfig, joint_ranges_rad
from training.motions.build import LibraryEntry, build_clip
from training.motions.kinematics import make_clip, player_model
from training.motions.quality import clip_quality
from training.motions.stroke_templates import WHOLE_BODY_SMASH, reach_template
from training.motions.strokes import plan_stroke, variations

MANIFEST = "manifest.json"
FILTER_VERSION = 3  # 2: the smash from WHOLE_BODY_SMASH; 3: reaching variations
PACES = (1.0, 0.95, 0.9, 0.85, 0.8, 0.75, 0.7, 0.65, 0.6, 0.55, 0.5)
TORQUE_FRACTION = 0.8  # of the motors' limits (the issue's margin for playing a clip away from home)
# The QP keeps each joint able to stop at its limit within this horizon (QPConfig.limit_horizon_s): short,
# so that the authored swings keep their speed (at 0.1 s the backhand drives came out 35 % slower).
LIMIT_HORIZON_S = 0.02
SETTLE_S = 0.4  # the last frame held this long after the clip, recorded
MAX_SLIDE_M = (
    0.03  # measured: forehand drives slide 2.7-3.2 cm at every pace from 0.5 to 0.8 (see docs/motions.md)
)
MAX_END_SPEED = 0.25  # m/s or rad/s: at rest
MAX_CONTACT_ERROR_M = 0.03  # the recorded paddle this close to the clip's at the contact step
PUSH_BACK_M = 0.1
GATE_P95 = 0.02  # of m g (force) and of m g x 1 m (torque): the root wrench the soles cannot supply


@dataclass(frozen=True)
class Attempt:
    pace: float
    ok: bool
    why: str
    contact_speed_mps: float
    paddle_error_m: float
    foot_slide_m: float
    peak_torque_fraction: float
    fell: bool


@dataclass(frozen=True)
class Gap:
    """The inverse-dynamics gate of one clip."""

    force_p95: float  # of m g
    torque_p95: float  # of m g x 1 m
    force_max: float
    torque_frames_over: int  # frames whose torques needed more than the motors' limits
    frames: int
    frames_over_fraction: int = 0  # frames whose torques needed more than TORQUE_FRACTION of them

    @property
    def passed(self) -> bool:
        return self.force_p95 <= GATE_P95 and self.torque_p95 <= GATE_P95 and self.torque_frames_over == 0

    # `torque_frames_over` counts frames over the motors' own limits; `frames_over_fraction` those over
    # TORQUE_FRACTION of them (the recording stayed within that fraction at every body step; what the
    # 120 fps finite differences of the recording add is measured here).


def _shift_for(clip: MotionClip) -> tuple[float, float, float]:
    return (-PUSH_BACK_M, 0.0, 0.0) if clip.skill.endswith("push") else (0.0, 0.0, 0.0)


def judge(r: ClipResult) -> str:
    """Why an attempt is not kept ("" when it is)."""
    # A step solved with the torque limits dropped still ran within them (its torques are clipped), but
    # the body was at its limits there and the clip is not what the controller tracked. Only the capture
    # point may go.
    bad = [k for k in r.statuses if k not in ("ok", "capture point dropped")]
    if r.fell:
        return "fell"
    if bad:
        return f"{sum(r.statuses[k] for k in bad)} steps {', '.join(sorted(bad))}"
    if r.foot_slide_m > MAX_SLIDE_M:
        return f"feet slid {100 * r.foot_slide_m:.1f} cm"
    if r.end_speed > MAX_END_SPEED:
        return f"not at rest at the end ({r.end_speed:.2f})"
    if r.paddle_error_m > MAX_CONTACT_ERROR_M:
        return f"paddle {100 * r.paddle_error_m:.1f} cm off at the contact step"
    return ""


def resample(
    clip: MotionClip, recorded: np.ndarray, dt_s: float, pace: float
) -> tuple[np.ndarray, int, float]:
    """Recorded qpos (one per body step from t = 0) at the clip's frame rate, with the contact (at
    clip time contact / pace) on a frame: (qpos, contact frame, time of frame 0)."""
    fps = clip.fps
    t_contact = clip.contact_frame / (fps * pace) if clip.contact_frame >= 0 else 0.0
    t0 = t_contact - math.floor(t_contact * fps + 1e-9) / fps
    t_end = (len(recorded) - 1) * dt_s
    times = t0 + np.arange(int(math.floor((t_end - t0) * fps + 1e-9)) + 1) / fps
    u = np.clip(times / dt_s, 0.0, len(recorded) - 1)
    i0 = np.minimum(u.astype(int), len(recorded) - 2)
    a = (u - i0)[:, None]
    q = (1 - a) * recorded[i0] + a * recorded[i0 + 1]
    q[:, 3:7] /= np.linalg.norm(q[:, 3:7], axis=1, keepdims=True)
    frame = int(round((t_contact - t0) * fps)) if clip.contact_frame >= 0 else -1
    return q, frame, t0


def filter_clip(clip: MotionClip, paces: Sequence[float] = PACES, kin: ClipKinematics | None = None,
                log: Callable[[str], None] = lambda s: None) -> tuple[MotionClip | None, list[Attempt]]:  # fmt: skip
    """The clip as the body performs it at the fastest pace it holds (None: no pace held), and every try."""
    config = clip.config
    kin = kin or ClipKinematics(config)
    qp = QPConfig(torque_fraction=TORQUE_FRACTION, limit_horizon_s=LIMIT_HORIZON_S)
    shift = _shift_for(clip)
    attempts: list[Attempt] = []
    name = str(clip.meta.get("name", clip.skill))
    for pace in paces:
        rec: list[np.ndarray] = []
        r = play_clip(clip, config, kin, speed=pace, shift=shift, qp=qp, settle_s=SETTLE_S, record=rec)
        why = judge(r)
        attempts.append(Attempt(pace, not why, why, r.contact_speed_mps, r.paddle_error_m, r.foot_slide_m,
                                r.peak_torque_fraction, r.fell))  # fmt: skip
        log(f"{name} at {pace:.2f}: {why or 'kept'}")
        if why:
            continue
        qpos, frame, t0 = resample(clip, np.array(rec), r.timestep_s, pace)
        # MuJoCo's joint limits are soft: the body may have pressed a joint slightly past one.
        lo, hi = joint_ranges_rad(config).T
        clamp = float(np.max(np.maximum(qpos[:, 7:] - hi, lo - qpos[:, 7:]).clip(min=0.0)))
        qpos[:, 7:] = np.clip(qpos[:, 7:], lo, hi)
        return _as_clip(clip, qpos, frame, t0, pace, shift, clamp), attempts
    return None, attempts


def _as_clip(clip: MotionClip, qpos: np.ndarray, frame: int, t0: float, pace: float, shift,
             clamp_rad: float) -> MotionClip:  # fmt: skip
    fps = clip.fps
    old = clip.meta.get("phases", {})
    phases = {k: int(np.clip(round((f / (fps * pace) - t0) * fps), 0, len(qpos) - 1)) for k, f in old.items()}
    phases["settled"] = len(qpos) - 1
    if frame >= 0:
        phases["contact"] = frame
    generator = {
        "name": FEASIBLE_GENERATOR,
        "version": FILTER_VERSION,
        "params": {
            "source": str(clip.meta.get("name", "")),
            "source_generator": clip.meta.get("generator", {}),
            "pace": pace,
            "shift_m": list(shift),
            "torque_fraction": TORQUE_FRACTION,
            "limit_horizon_s": LIMIT_HORIZON_S,
            "settle_s": SETTLE_S,
            "joint_clamp_rad": clamp_rad,  # the most a recorded joint was past its limit (clamped)
            "phases": phases,
        },
    }
    planted = np.ones((len(qpos), 2), dtype=bool)
    return make_clip(player_model(clip.config), qpos, fps, clip.skill, frame, planted, generator,
                     str(clip.meta.get("name", "")))  # fmt: skip


# -- the gate ------------------------------------------------------------------------------------------


def inverse_dynamics_gap(clip: MotionClip, torque_fraction: float = TORQUE_FRACTION) -> Gap:
    """Per frame: the floating-base wrench the clip's motion needs (mj_inverse, contacts off), less the
    best friction-pyramid forces at the planted soles' corners (QPConfig's corners and mu) with the joint
    torques then within `torque_fraction` of the motors' limits, else within the limits, else without
    (each such frame counted). The leftover, as fractions of m g and m g x 1 m."""
    config = clip.config
    world = build_body_world([config], motors=[True])
    m, p = world.model, world.players[0]
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    d = mujoco.MjData(m)
    qp = InverseDynamicsQP(m, p, QPConfig())
    levels = (torque_fraction * qp.limits, qp.limits, None)
    track = ClipTrack(clip, config)
    q_slice, v_slice = slice(p.root_qpos.start, p.joint_qpos.stop), qp.dofs
    mg = qp.mass * GRAVITY_MPS2
    forces, torques, over, over_fraction = [], [], 0, 0
    jp = np.zeros((3, m.nv))
    for f in range(clip.n_frames):
        d.qpos[q_slice], d.qvel[v_slice], d.qacc[v_slice] = track.qpos[f], track.qvel[f], track.qacc[f]
        mujoco.mj_inverse(m, d)
        need = d.qfrc_inverse[v_slice].copy()
        jc = np.zeros((24, qp.nv))
        for c, pos in enumerate(np.vstack([qp.corners(d, 0), qp.corners(d, 1)])):
            mujoco.mj_jac(m, d, jp, None, pos, qp.foot_bodies[c // 4])
            jc[3 * c : 3 * c + 3] = jp[:, v_slice]
        supply = jc.T @ qp.e_block  # (37, 32): generalised force of beta
        planted = np.repeat(np.asarray(clip.foot_contact[f], bool), 16)
        a = supply[0:6][:, planted]
        beta, level = _root_fit(a, need[0:6], supply[6:][:, planted], need[6:], levels)
        over_fraction += level > 0
        over += level > 1
        left = need[0:6] - a @ beta
        forces.append(float(np.linalg.norm(left[0:3])) / mg)
        torques.append(float(np.linalg.norm(left[3:6])) / mg)
    return Gap(float(np.percentile(forces, 95)), float(np.percentile(torques, 95)), float(max(forces)), over,
               clip.n_frames, over_fraction)  # fmt: skip


def _root_fit(a, b, a_tau, need_tau, levels) -> tuple[np.ndarray, int]:
    """min |a beta - b|^2, beta >= 0, with |need_tau - a_tau beta| <= the first of `levels` (torque limits;
    None: none) that some beta allows; that level's index."""
    n = a.shape[1]
    if n == 0:
        ok = [lim is None or bool(np.all(np.abs(need_tau) <= lim)) for lim in levels]
        return np.zeros(0), ok.index(True)
    hess = np.ascontiguousarray(a.T @ a + 1e-9 * np.eye(n))
    grad = np.ascontiguousarray(-a.T @ b)
    for i, lim in enumerate(levels):
        rows = [np.eye(n)]
        lo, hi = [np.zeros(n)], [np.full(n, 1e9)]
        if lim is not None:
            rows.append(a_tau)
            lo.append(need_tau - lim)
            hi.append(need_tau + lim)
        x, _, flag, _ = daqp.solve(hess, grad, np.ascontiguousarray(np.vstack(rows)),
                                   np.concatenate(hi), np.concatenate(lo), np.zeros(sum(len(v) for v in lo), np.int32))  # fmt: skip
        if flag >= 1:
            return np.asarray(x), i
    return np.zeros(n), len(levels) - 1


# -- the library -----------------------------------------------------------------------------------------


def _entry(
    name: str, clip: MotionClip | None, attempts: list[Attempt], gap: Gap | None, source: Gap | None
) -> dict:
    e = {"source": name, "attempts": [asdict(a) for a in attempts]}
    if clip is not None:
        e.update(pace=clip.meta["generator"]["params"]["pace"], frames=clip.n_frames,
                 foot_slide_m=clip_quality(clip).foot_slide_m)  # fmt: skip
        if clip.contact_frame >= 0:
            e["contact_speed_mps"] = clip.contact_speed_mps
    if gap is not None:
        e["gate"] = {**asdict(gap), "passed": gap.passed}
    if source is not None:
        e["source_gate"] = {**asdict(source), "passed": source.passed}
    return e


SMASH = "forehand_smash"
SMASH_GENERATOR = "training.motions.strokes (WHOLE_BODY_SMASH)"


def whole_body_smash(name: str) -> MotionClip:
    """The smash variation `name` (forehand_smash_NN) planned from WHOLE_BODY_SMASH: the feasible library's
    source for the smash (no authored smash stands in place at any pace; stroke_templates.py says why)."""
    v = next(v for v in variations(SMASH, WHOLE_BODY_SMASH) if v.name == name)
    return build_clip(
        LibraryEntry(name, SMASH_GENERATOR, v.index, lambda pm: plan_stroke(pm, v, WHOLE_BODY_SMASH))
    )


REACH_GENERATOR = "training.motions.strokes (reach_template)"
# Not the forehand drive: 3 of its 12 reaching variations stood under the filter (the wide ones' feet went soft),
# and those returned 25 of 29 drill balls against its usual variations' 110 of 113 (session 22).
REACH_SKILLS = ("forehand_push", "backhand_drive", "backhand_push")


def reach_names() -> list[str]:
    return [
        f"{sk}{REACH_MARK}{v.index:02d}" for sk in REACH_SKILLS for v in variations(sk, reach_template(sk))
    ]


def reach_stroke(name: str) -> MotionClip:
    """The reaching variation `name` (`reach_names`) planned from its skill's `reach_template`."""
    skill, index = name.split(REACH_MARK)
    template = reach_template(skill)
    v = next(v for v in variations(skill, template) if v.index == int(index))
    return build_clip(LibraryEntry(name, REACH_GENERATOR, v.index, lambda pm: plan_stroke(pm, v, template)))


def _filter_one(item: Path | str) -> tuple[str, MotionClip | None, dict]:
    """Filter and gate one source: a clip file, or the name of a WHOLE_BODY_SMASH or reaching variation."""
    if isinstance(item, Path):
        clip = load_clip(item)
    else:
        clip = reach_stroke(item) if REACH_MARK in item else whole_body_smash(item)
    stem = item.stem if isinstance(item, Path) else item
    paces = PACES if clip.contact_frame >= 0 else (1.0,)
    out, attempts = filter_clip(clip, paces, ClipKinematics(clip.config))
    gap = inverse_dynamics_gap(out) if out is not None else None
    source = inverse_dynamics_gap(clip) if clip.contact_frame >= 0 else None
    return stem, (out if out is not None and gap.passed else None), _entry(stem, out, attempts, gap, source)


def _logged(results, log):
    for stem, out, entry in results:
        gate = entry.get("gate")
        log(f"{stem}: " + (f"pace {entry['pace']}, {entry.get('contact_speed_mps', 0.0):.2f} m/s, gate force p95 "
                           f"{gate['force_p95']:.4f}, torque p95 {gate['torque_p95']:.4f}, passed {gate['passed']}"
                           if gate else "no pace holds: " + "; ".join(a["why"] for a in entry["attempts"])))  # fmt: skip
        yield stem, out, entry


def build_feasible(src_dir: str | Path = DEFAULT_MOTIONS, out_dir: str | Path = FEASIBLE_MOTIONS,
                   names: Sequence[str] | None = None, jobs: int = 1,
                   log: Callable[[str], None] = lambda s: None, keep: bool = False) -> dict:  # fmt: skip
    """Filter every stroke clip of `src_dir` (or `names`) and the ready stance, gate the results, and
    write the clips that pass with a manifest into `out_dir` (replaced as a whole, atomically). Clips that
    no pace holds or that fail the gate are left out and listed. `jobs` processes share the clips.
    `keep`: the sources `out_dir`'s manifest already lists are not filtered again; its clips are kept as
    they are (each listed entry says which build made it) and only the new sources are added."""
    src_dir, out_dir = Path(src_dir), Path(out_dir)
    paths = [
        pth
        for pth in sorted(src_dir.glob("*.npz"))
        if pth.stem == "ready" or load_clip(pth).contact_frame >= 0
    ]
    # The smash comes from its re-authored template, not from src_dir's authored clips.
    items: list[Path | str] = [pth for pth in paths if not pth.stem.startswith(SMASH + "_")]
    items += [v.name for v in variations(SMASH, WHOLE_BODY_SMASH)]
    items += reach_names()
    if names:
        items = [
            it
            for it in items
            if (it.stem if isinstance(it, Path) else it) in set(names) or it == src_dir / "ready.npz"
        ]
    before = json.loads((out_dir / MANIFEST).read_text()) if keep and (out_dir / MANIFEST).exists() else None
    if before is not None:
        items = [it for it in items if (it.stem if isinstance(it, Path) else it) not in before["sources"]]
    start = time.perf_counter()
    clips: dict[str, MotionClip] = {}
    entries: dict[str, dict] = dict(before["sources"]) if before is not None else {}
    with ProcessPoolExecutor(max(jobs, 1)) as pool:
        results = pool.map(_filter_one, items)
        done = [(stem, out, entry) for stem, out, entry in _logged(results, log)]
    for stem, out, entry in done:
        entries[stem] = entry
        if out is not None:
            clips[stem] = out
    kept = before["clips"] if before is not None else []
    if "ready" not in clips and not any(c["name"] == "ready" for c in kept):
        raise RuntimeError(f"the ready stance did not hold under the filter; {out_dir} left untouched")
    staging = out_dir.parent / f".{out_dir.name}.staging-{os.getpid()}"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    listed = []
    for c in kept:
        shutil.copy2(out_dir / c["file"], staging / c["file"])
        listed.append({"build": before.get("build", 1)} | c)
    build = before.get("build", 1) + 1 if before is not None else 1
    for name, clip in clips.items():
        path = save_clip(clip, staging / f"{name}.npz")
        e = entries[name]
        listed.append({"file": path.name, "name": name, "skill": clip.skill, "contact_frame": clip.contact_frame,
                       "frames": clip.n_frames, "pace": e["pace"], "contact_speed_mps": e.get("contact_speed_mps"),
                       "sha256": hashlib.sha256(path.read_bytes()).hexdigest(), "build": build})  # fmt: skip
    manifest = {
        "format_version": FORMAT_VERSION,
        "fps": float(next(iter(clips.values())).fps) if clips else before["fps"],
        "build": build,  # builds on this directory (`keep`); each clip says which made it
        "made_by": "python -m training.motions feasible",
        "player": {"handedness": PlayerConfig().handedness, "height_m": PlayerConfig().height_m},
        "versions": {pkg: version(pkg) for pkg in ("daqp", "mujoco", "numpy")},
        "filter_version": FILTER_VERSION,
        "source": str(src_dir.name),
        "smash_source": SMASH_GENERATOR,
        "reach_source": REACH_GENERATOR,
        "paces": list(PACES),
        "torque_fraction": TORQUE_FRACTION,
        "limit_horizon_s": LIMIT_HORIZON_S,
        "max_slide_m": MAX_SLIDE_M,
        "gate_p95": GATE_P95,
        "build_s": round(time.perf_counter() - start, 1),
        "clips": listed,
        "summary": summary(entries),
        "sources": entries,
    }
    with atomic_write(staging / MANIFEST, suffix=".json") as tmp:
        Path(tmp).write_text(json.dumps(manifest, indent=1) + "\n")
    old = out_dir.parent / f".{out_dir.name}.old-{os.getpid()}"
    if out_dir.exists():
        out_dir.rename(old)
    staging.rename(out_dir)
    shutil.rmtree(old, ignore_errors=True)
    return manifest


def summary(entries: dict[str, dict]) -> dict:
    """Per skill: clips kept, the paces, the paddle speed at contact, the gate, and the source's gate."""
    out: dict[str, dict] = {}
    for e in entries.values():
        skill = e["source"].rsplit("_", 1)[0] if e["source"] != "ready" else "ready"
        s = out.setdefault(skill, {"clips": 0, "kept": 0, "paces": [], "speeds": [], "force_p95": [],
                                   "source_force_p95": [], "source_passed": 0})  # fmt: skip
        s["clips"] += 1
        if "gate" in e and e["gate"]["passed"]:
            s["kept"] += 1
            s["paces"].append(e["pace"])
            if "contact_speed_mps" in e:
                s["speeds"].append(e["contact_speed_mps"])
            s["force_p95"].append(e["gate"]["force_p95"])
        if "source_gate" in e:
            s["source_force_p95"].append(e["source_gate"]["force_p95"])
            s["source_passed"] += e["source_gate"]["passed"]
    for s in out.values():
        for k in ("paces", "speeds", "force_p95", "source_force_p95"):
            v = s.pop(k)
            if v and k != "speeds":
                s[k] = [round(min(v), 4), round(float(np.median(v)), 4), round(max(v), 4)]
            elif v:
                s["contact_speed_mps"] = [round(min(v), 2), round(float(np.median(v)), 2), round(max(v), 2)]
    return out
