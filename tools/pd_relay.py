"""What a perfect student of the whole-body controller would do through the learned tracker's actuators
(issue "Learned skill level", distillation): each stroke clip of the feasible library played in place on
the PD-actuated body, its PD targets set every N body steps from the whole-body controller's torques at
that state (sim_backend.wbc.pd) and held in between, as a policy acting at 240 / N Hz holds its action.
N = 8 is the imitation policy's 30 Hz. The paddle against the clip's at the exact contact step and falls,
per N; N = 1 shows the conversion itself is sound (the controller's own precision).

    .venv/bin/python tools/pd_relay.py [--per-skill 4] [--periods 1,2,4,8] [--ramp]

`--ramp`: within a hold the targets move on with the joints' velocity (an action with a target velocity).
Writes docs/results/pd_relay.json and prints a markdown table.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim_backend.io.atomic import atomic_write  # noqa: E402
from sim_backend.skill.reference import StrokeLibrary  # noqa: E402
from sim_backend.wbc.body import BodyController, Command  # noqa: E402
from sim_backend.wbc.clip_play import FALL_PELVIS_Z_M, SETTLE_S, _paddle_at  # noqa: E402
from sim_backend.wbc.pd import pd_targets  # noqa: E402
from sim_backend.wbc.stance import whole_body_library  # noqa: E402
from sim_backend.wbc.tasks import TaskWeights  # noqa: E402
from sim_backend.wbc.track import ClipKinematics, ClipTrack  # noqa: E402
from sim_backend.world.body_world import build_body_world  # noqa: E402
from sim_backend.world.humanoid import PlayerConfig  # noqa: E402

PUSH_BACK_M = 0.1  # as the feasible library played the pushes (training/motions/feasible.py)


def relay(clip, period: int, ramp: bool, config: PlayerConfig, kin: ClipKinematics,
          weights: TaskWeights = TaskWeights()) -> dict:  # fmt: skip
    """Play `clip` in place on the PD body with the whole-body controller's torques as targets held over
    `period` body steps; the paddle at the contact step against the clip's, and whether it fell."""
    shift = np.array([-PUSH_BACK_M, 0.0, 0.0]) if clip.skill.endswith("push") else np.zeros(3)
    motor, pd = build_body_world([config], motors=[True]), build_body_world([config], motors=[False])
    mm, pm, mp, pp = motor.model, pd.model, motor.players[0], pd.players[0]
    dm, dp = mujoco.MjData(mm), mujoco.MjData(pm)
    track = ClipTrack(clip, config, kin)
    dp.qpos[pp.root_qpos.start : pp.joint_qpos.stop] = track.qpos[0]
    dp.qpos[pp.root_qpos.start : pp.root_qpos.start + 3] += shift
    dp.qvel[pp.root_qvel.start : pp.joint_qvel.stop] = track.qvel[0]
    mujoco.mj_forward(pm, dp)
    teacher = BodyController(mm, mp, weights)
    joints = pm.actuator_trnid[pp.actuator_ids, 0]
    vadr = pm.jnt_dofadr[joints]
    t_contact = clip.contact_frame / track.fps
    h = pm.opt.timestep
    measured, fell = None, False
    held, held_t, held_v = None, 0.0, None
    for k in range(int(round((track.duration_s + SETTLE_S) / h))):
        t = float(dp.time)
        if measured is None and abs(t - t_contact) <= 0.5 * h:
            measured = _paddle_at(pm, dp, pp, clip, 1.0, shift)
        if k % period == 0:
            dm.qpos[:], dm.qvel[:], dm.time = dp.qpos, dp.qvel, dp.time
            mujoco.mj_forward(mm, dm)
            window = -weights.contact_before_s <= t - t_contact <= weights.contact_after_s
            cmd = Command(track.sample(t, 0.0, shift),
                          paddle_weight=weights.paddle_contact if window else weights.paddle_free)  # fmt: skip
            sol = teacher.step(t, dm, cmd).solution
            qacc = sol.qacc[6:]
            held = pd_targets(pm, pp.actuator_ids, dp.qpos, dp.qvel, dm.ctrl[mp.actuator_ids], qacc)
            held_t, held_v = t, dp.qvel[vadr] + 0.5 * period * h * qacc
        dp.ctrl[pp.actuator_ids] = held + (held_v * (t - held_t) if ramp else 0.0)
        mujoco.mj_step(pm, dp)
        if dp.qpos[pp.root_qpos.start + 2] < FALL_PELVIS_Z_M or not np.all(np.isfinite(dp.qvel)):
            fell = True
            break
    pos, face, vel = measured if measured is not None else (math.nan,) * 3
    return {"paddle_cm": 100 * pos, "face_deg": face, "vel_mps": vel, "fell": fell}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--per-skill", type=int, default=4)
    ap.add_argument("--periods", default="1,2,4,8")
    ap.add_argument("--ramp", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "results" / "pd_relay.json")
    args = ap.parse_args(argv)
    periods = [int(x) for x in args.periods.split(",")]
    config = PlayerConfig()
    kin = ClipKinematics(config)
    lib = whole_body_library(StrokeLibrary.load(config=config))
    start = time.perf_counter()
    rows = []
    for skill, strokes in lib.strokes.items():
        picks = np.linspace(0, len(strokes) - 1, min(args.per_skill, len(strokes))).round().astype(int)
        for i in picks:
            clip = strokes[i].clip
            row = {"clip": clip.meta.get("name", skill), "skill": skill}
            for n in periods:
                row[str(n)] = relay(clip, n, args.ramp, config, kin)
            rows.append(row)
            print(json.dumps(row, default=float), flush=True)
    table = {}
    for n in periods:
        for skill in lib.strokes:
            r = [row[str(n)] for row in rows if row["skill"] == skill]
            table.setdefault(str(n), {})[skill] = {
                "paddle_cm_median": float(np.nanmedian([x["paddle_cm"] for x in r])),
                "paddle_cm_max": float(np.nanmax([x["paddle_cm"] for x in r])),
                "face_deg_median": float(np.nanmedian([x["face_deg"] for x in r])),
                "falls": int(sum(x["fell"] for x in r)),
                "clips": len(r),
            }
    out = {"ramp": args.ramp, "periods": periods, "per_skill": args.per_skill, "table": table, "rows": rows,
           "wall_s": round(time.perf_counter() - start, 1)}  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(args.out, suffix=".json") as tmp:
        Path(tmp).write_text(json.dumps(out, indent=1, default=float) + "\n")
    print("| skill | " + " | ".join(f"{240 // n} Hz (N={n})" for n in periods) + " |")
    print("|---|" + "---|" * len(periods))
    for skill in lib.strokes:
        cells = [table[str(n)][skill] for n in periods]
        print(f"| {skill} | " + " | ".join(f"{c['paddle_cm_median']:.1f} cm (max {c['paddle_cm_max']:.1f}), "
                                          f"{c['face_deg_median']:.1f} deg, {c['falls']}/{c['clips']} fell"
                                          for c in cells) + " |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
