"""A stroke clip played in place by the whole-body controller, and what the user would see of it: the
paddle at the exact contact step against the clip's, the feet's slide, a fall, the peak torques, and the
physics the controller promised (no external wrench, forces in their cones, torques in their limits)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from sim_backend.skill.clip_format import paddle_normal
from sim_backend.skill.motion_clip import MotionClip
from sim_backend.wbc.body import BodyController, Command
from sim_backend.wbc.qp import QPConfig
from sim_backend.wbc.tasks import TaskWeights
from sim_backend.wbc.track import ClipKinematics, ClipTrack
from sim_backend.world.body_world import MAX_BODY_SPEED, build_body_world
from sim_backend.world.humanoid import PlayerConfig

FALL_PELVIS_Z_M = 0.6
SETTLE_S = 0.25  # played on after the clip's end


@dataclass
class ClipResult:
    name: str
    skill: str
    paddle_error_m: float  # at the contact step
    face_error_deg: float
    velocity_error_mps: float
    contact_speed_mps: float  # the clip's paddle speed at contact
    foot_slide_m: float  # largest move of a foot on the floor over the clip
    fell: bool
    peak_torque_fraction: float
    max_root_residual: float  # |M qacc + h - Jc^T f| on the floating-base rows, N or N m
    max_cone_violation_n: float  # how far a corner force left its friction pyramid
    steps: int
    statuses: dict[str, int] = field(default_factory=dict)
    end_speed: float = 0.0  # the largest |qvel| (m/s or rad/s) at the end: at rest or not
    timestep_s: float = 0.0  # the body step the clip was played at (what `record` holds one qpos per)


def play_clip(clip: MotionClip, config: PlayerConfig = PlayerConfig(), kin: ClipKinematics | None = None,
              weights: TaskWeights = TaskWeights(), speed: float = 1.0, shift=(0.0, 0.0, 0.0),
              qp: QPConfig = QPConfig(), settle_s: float = SETTLE_S,
              record: list[np.ndarray] | None = None) -> ClipResult:  # fmt: skip
    """Start the body in the clip's first frame and play it to its end (and `settle_s` beyond), at
    `speed` times the clip's own pace, moved by `shift` on the floor (the push clips' thighs reach 2-7 cm
    into the solid table's edge where they were authored: play them from further back). With `record`,
    the body's qpos before every step and after the last is appended to it (what the body did)."""
    shift = np.asarray(shift, float)
    world = build_body_world([config], motors=[True])
    m, p = world.model, world.players[0]
    d = mujoco.MjData(m)
    track = ClipTrack(clip, config, kin, speed)
    d.qpos[p.root_qpos.start : p.joint_qpos.stop] = track.qpos[0]
    d.qpos[p.root_qpos.start : p.root_qpos.start + 3] += shift
    d.qvel[p.root_qvel.start : p.joint_qvel.stop] = track.qvel[0]
    mujoco.mj_forward(m, d)
    body = BodyController(m, p, weights, qp)
    qp = body.qp
    q_slice = slice(p.root_qpos.start, p.joint_qpos.stop)
    t_contact = clip.contact_frame / track.fps
    feet0 = d.geom_xpos[qp.foot_geoms][:, 0:2].copy()
    slide, peak, residual, cone = 0.0, 0.0, 0.0, 0.0
    measured = None
    diverged = False
    statuses: dict[str, int] = {}
    steps = int(round((track.duration_s + settle_s) / m.opt.timestep))
    mu = qp.cfg.friction
    for _ in range(steps):
        t = float(d.time)
        if measured is None and abs(t - t_contact) <= 0.5 * m.opt.timestep:
            measured = _paddle_at(m, d, p, clip, speed, shift)
        dt_c = t - t_contact
        window = -weights.contact_before_s <= dt_c <= weights.contact_after_s
        cmd = Command(
            track.sample(t, 0.0, shift),
            paddle_weight=weights.paddle_contact if window else weights.paddle_free,
        )
        if record is not None:
            record.append(d.qpos[q_slice].copy())
        log = body.step(t, d, cmd)
        statuses[log.status] = statuses.get(log.status, 0) + 1
        sol = log.solution
        peak = max(peak, float(np.max(np.abs(sol.tau) / qp.limits)))
        residual = max(residual, float(np.max(np.abs(sol.root_residual))))
        f = sol.forces
        cone = max(cone, float(np.max(np.hypot(f[:, 0], f[:, 1]) - mu * f[:, 2])))
        cone = max(cone, float(np.max(-f[:, 2])))
        mujoco.mj_step(m, d)
        if not np.all(np.isfinite(d.qvel)) or np.max(np.abs(d.qvel)) > MAX_BODY_SPEED:
            diverged = True  # counted as a fall; stepping a diverged body can crash MuJoCo
            break
        slide = max(slide, float(np.max(np.linalg.norm(d.geom_xpos[qp.foot_geoms][:, 0:2] - feet0, axis=1))))
    if record is not None:
        record.append(d.qpos[q_slice].copy())
    if not diverged:
        mujoco.mj_forward(m, d)
    end_speed = math.inf if diverged else float(np.max(np.abs(d.qvel[p.root_qvel.start : p.joint_qvel.stop])))
    fell = diverged or bool(d.xpos[qp.pelvis][2] < FALL_PELVIS_Z_M)
    pos_err, face_err, vel_err = measured if measured is not None else (np.nan,) * 3
    contact_speed = (
        speed * float(np.linalg.norm(clip.paddle_vel[clip.contact_frame])) if clip.contact_frame >= 0 else 0.0
    )
    return ClipResult(str(clip.meta.get("name", "")), clip.skill, pos_err, face_err, vel_err, contact_speed, slide, fell,
                      peak, residual, cone, steps, statuses, end_speed, float(m.opt.timestep))  # fmt: skip


def _paddle_at(m, d, p, clip: MotionClip, speed: float, shift: np.ndarray) -> tuple[float, float, float]:
    f = clip.contact_frame
    mujoco.mj_forward(m, d)
    site = p.paddle_site_id
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, site, vel, 0)
    have_n = d.site_xmat[site].reshape(3, 3)[:, 2]
    want_n = paddle_normal(np.asarray(clip.paddle_quat[f], float))
    return (
        float(np.linalg.norm(d.site_xpos[site] - (clip.paddle_pos[f] + shift))),
        float(np.degrees(np.arccos(np.clip(float(want_n @ have_n), -1.0, 1.0)))),
        float(np.linalg.norm(vel[3:] - speed * np.asarray(clip.paddle_vel[f], float))),
    )
