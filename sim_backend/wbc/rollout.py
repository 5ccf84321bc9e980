"""The whole-body player's paddle at a planned contact step, known before it: the body rolled out on a copy
of its world with its own controller (exact: the ball is not in the body world and the bodies do not touch),
and the face aimed again where the paddle will arrive slower than the clip's swing.

Measured in rallies (docs/wbc.md, "The paddle at the contact step, known in advance"): the rollout's paddle
velocity is the real one at that step (median error 0); the pushes that landed on their own side met the
ball at 0.2-0.75 of their goal speed, the arm at the end of its reach.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from sim_backend.ballistics.flight import BallState
from sim_backend.skill.ball_control import far_half_centre
from sim_backend.wbc.aim import axis_turn, face_for_stroke, in_safe_court, landing_xy
from sim_backend.wbc.segment import Segment

# What a rollout saves and puts back on the player (besides its event and contact lists and the QP's warm start).
_STATE = ("segment", "steps", "balance", "balance_end_s", "blend", "last_sample", "last", "_data", "_t")


def predict_paddle(player, t_s: float, data: mujoco.MjData, seg: Segment) -> np.ndarray | None:
    """The paddle's linear velocity at `seg`'s planned contact step, from a rollout of this body on a copy
    of the body world from `data` at `t_s` with `player`'s controller (the other body held at its torques: the
    bodies do not touch; the ball is not in the body world). `player` is left as it was. None: the
    rollout did not reach the contact step."""
    if player._scratch is None:
        player._scratch = mujoco.MjData(player.model)
    d = player._scratch
    mujoco.mj_copyData(d, player.model, data)
    saved = {k: getattr(player, k) for k in _STATE}
    events, contacts, logged = list(player.events), list(player.contacts), seg.logged
    body = player.body
    body_saved = (body.failures, body.last, body.hold_qpos, dict(body.qp._duals))
    site = player.p.paddle_site_id
    vel = np.zeros(6)
    found = None
    player._rolling = True
    try:
        dt, t, n0 = player.model.opt.timestep, t_s, len(player.contacts)
        for _ in range(int((seg.t_contact_s - t_s) / dt) + 3):
            player.act(t, d)
            if len(player.contacts) > n0:  # the contact step (its state was forwarded to measure it)
                mujoco.mj_objectVelocity(player.model, d, mujoco.mjtObj.mjOBJ_SITE, site, vel, 0)
                found = vel[3:].copy()
                break
            if player.segment is not seg:
                break
            mujoco.mj_step2(player.model, d)
            mujoco.mj_step1(player.model, d)
            t += dt
    finally:
        player._rolling = False
        for k, v in saved.items():
            setattr(player, k, v)
        player.events[:], player.contacts[:], seg.logged = events, contacts, logged
        body.failures, body.last, body.hold_qpos, body.qp._duals = body_saved
    return found


def reaim(player, t_s: float, data: mujoco.MjData, seg: Segment) -> None:
    """Shortly before the contact: where the ball goes with the paddle velocity the body will have at the
    contact step (a rollout, `predict_paddle`); where the aimed face would no longer land it on the far
    half, the face aimed again for that velocity (the arm at the end of its reach arrives slower than the
    clip's swing: measured in rallies, the pushes that landed on their own side met the ball at 0.2-0.75
    of their goal speed)."""
    if seg.aim_normal is None or seg.at_contact is None:
        return
    v = predict_paddle(player, t_s, data, seg)
    if v is None:
        return
    seg.predicted_vel = v
    at = seg.choice.ball_at_contact()
    target = far_half_centre(player.side) if seg.target_xy is None else seg.target_xy
    far = 1.0 if target[0] >= 0 else -1.0
    land = landing_xy(player.planner, at, v, seg.aim_normal, player.arc_m)
    if land is not None and in_safe_court(land, far, player.cfg.reaim_margin_m):
        return
    n, miss = face_for_stroke(player.planner, at, v, target, seg.aim_normal, player._face_starts(at, target),
                              player.cfg.face_tolerance_m, player.cfg.face_turn_cost_m_per_rad,
                              math.radians(player.cfg.reaim_turn_deg), player.arc_m, seg.spin)  # fmt: skip
    if not math.isfinite(miss):
        n, miss = rescue_face(player, at, v, target, seg.aim_normal)
    if not math.isfinite(miss):
        player.events.append(f"t={t_s:.3f}: the paddle will meet the ball at {np.linalg.norm(v):.2f} m/s; "
                           "no face near the aimed one lands it")  # fmt: skip
        return
    turned = math.degrees(math.acos(float(np.clip(abs(n @ seg.aim_normal), 0.0, 1.0))))
    seg.aim_face(at.pos, np.asarray(n, float), miss)
    player.events.append(f"t={t_s:.3f}: the paddle will meet the ball at {np.linalg.norm(v):.2f} m/s; "
                       f"face aimed again ({turned:.1f} deg)")  # fmt: skip


def rescue_face(
    player, at: BallState, swing: np.ndarray, target, aimed: np.ndarray
) -> tuple[np.ndarray, float]:
    """The face within `reaim_turn_deg` of `aimed` that lands `at`, struck at `swing`, on the far half
    `reaim_margin_m` inside its lines, nearest the target (aimed at it and at two shorter points on its
    line: a slow paddle's ball lands short), from `aimed` and from it tilted 9 and 17 degrees up and down.
    The least miss plus 1 m per radian of turn wins; none: (`aimed`, inf)."""
    far = 1.0 if target[0] >= 0 else -1.0
    side = np.cross(aimed, [0.0, 0.0, 1.0])
    side = side / max(float(np.linalg.norm(side)), 1e-9)
    starts = [aimed, *(axis_turn(side, a) @ aimed for a in (0.15, -0.15, 0.3, -0.3))]
    aims = [tuple(target), *((far * x, float(target[1])) for x in (0.45, 0.65) if x < far * target[0])]
    limit = math.radians(player.cfg.reaim_turn_deg)
    best, best_cost = (aimed, math.inf), math.inf
    for aim in aims:
        for n0 in starts:
            n, _ = player.planner.face_for_swing(at, tuple(swing), aim, tuple(n0), over_net=False)
            n = np.asarray(n, float)
            turn = math.acos(float(np.clip(abs(n @ aimed), 0.0, 1.0)))
            land = landing_xy(player.planner, at, swing, n)
            if turn > limit or land is None or not in_safe_court(land, far, player.cfg.reaim_margin_m):
                continue
            miss = float(np.hypot(land[0] - target[0], land[1] - target[1]))
            if miss + turn < best_cost:
                best, best_cost = (n, miss), miss + turn
    return best
