"""`python -m training evaluate-skills`: the drill on two ball distributions, the metrics, the report.

Writes docs/results/skills.json and docs/results/skills.md (atomically): for each evaluated
controller, Table 1's metrics on balls from the training distribution (sim_backend.ballistics.launcher's
LaunchSpec) and the hard one (HARD_LAUNCH), with the ball count behind every figure, and the
tracking precision of the imitation policy (paddle error at each clip's contact frame).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from sim_backend.ballistics.launcher import HARD_LAUNCH, LaunchSpec
from sim_backend.io.atomic import atomic_write
from sim_backend.skill.bundle import Policy
from sim_backend.skill.catalog import SKILLS
from sim_backend.skill.controller import SkillController
from sim_backend.skill.motion_clip import MotionClip
from sim_backend.skill.reference import Placement, Reference, StrokeLibrary
from sim_backend.world.dimensions import PADDLE
from sim_backend.world.humanoid import PlayerConfig
from training.drill import run_drill
from training.evaluation.metrics import CENTRED_M, summarize
from training.motions.discriminators import TestDiscriminators
from training.provenance import portable

# The default rows of the report (training/commands/evaluate.py builds them; the pipeline's install
# reads them).
ROW_OURS = "ours: skill + universal, mixer"
ROW_COMMANDED = "commanded skill only (no mixer)"
ROW_ET = "ET: explicit transitions"
ROW_ASE = "ASE-style: universal only"
ROW_ANALYTIC = "commanded skill, analytic ball control"

TARGETS = {"avg_hits": 11.0, "avg_landing_error_m": 0.26, "skill_accuracy": 0.76}
PAPER = {
    "avg_hits": 10.93,
    "avg_landing_error_m": 0.26,
    "skill_accuracy": 0.76,
    "discriminator_score": 5.72,
    "diversity_score": 8.01,
}


def contact_precision(policy: Policy, clips: list[MotionClip]) -> dict[str, dict[str, float]]:
    """Per skill: median paddle position (m) and velocity (m/s) error at the contact frame, each clip
    tracked from its first frame with the policy's own law (training/imitation/env.py), and the share
    of clips tracked to the contact without a fall."""
    import mujoco

    from training.imitation.env import ImitationConfig, ImitationEnv

    strokes = [c for c in clips if c.contact_frame >= 0]
    n = len(strokes)
    cfg = ImitationConfig(
        max_steps=10_000,
        velocity_feedforward=bool(policy.manifest.get("velocity_feedforward", False)),
        action_scale_rad=float(policy.manifest.get("action_scale_rad", 0.5)),
    )
    env = ImitationEnv(n, strokes, cfg, seed=0)
    p = env.player
    for i in range(n):
        env.refs[i] = Reference(Placement(env.strokes[i], 0.0, 0.0, np.zeros(3)))
    env.time_s[:] = 0.0
    env.steps[:] = 0
    env.bodies.reset_ready(np.arange(n))
    for i in range(n):
        q, v, _ = env.refs[i].sample(0.0)
        env.bodies.qpos[i, p.root_qpos.start : p.joint_qpos.stop] = q
        env.bodies.qvel[i, p.root_qvel.start : p.joint_qvel.stop] = v
    env.bodies.batch.forward(np.arange(n), stage=mujoco.mjtStage.mjSTAGE_VEL)
    obs = env._observe()
    latent = np.zeros((n, policy.obs_spec.size - obs.shape[1]), np.float32)
    if latent.shape[1]:
        latent[:, 0] = 1.0
    alive = np.ones(n, bool)
    pos_err, vel_err = np.full(n, np.nan), np.full(n, np.nan)
    contact_t = np.array([c.contact_frame / c.fps for c in strokes])
    for _ in range(int(contact_t.max() * cfg.control_hz) + 2):
        result = env.step(policy.act(np.concatenate([obs, latent], 1)))
        alive &= ~result.info["failed"]
        obs = result.obs
        ps = env.bodies.paddles()
        for i, c in enumerate(strokes):
            if np.isnan(pos_err[i]) and alive[i] and env.time_s[i] >= contact_t[i] - 0.5 / cfg.control_hz:
                pos_err[i] = np.linalg.norm(ps.pos[i, 0] - c.paddle_pos[c.contact_frame])
                vel_err[i] = np.linalg.norm(ps.vel[i, 0] - c.paddle_vel[c.contact_frame])
    out = {}
    for skill in SKILLS:
        idx = [i for i, c in enumerate(strokes) if c.skill == skill]
        out[skill] = {
            "clips": len(idx),
            "reached_contact": float(np.mean(~np.isnan(pos_err[idx]))),
            "paddle_error_m": float(np.nanmedian(pos_err[idx]))
            if np.any(~np.isnan(pos_err[idx]))
            else math.nan,
            "paddle_velocity_error_mps": float(np.nanmedian(vel_err[idx]))
            if np.any(~np.isnan(vel_err[idx]))
            else math.nan,
        }
    return out


class _Logged:
    """A mixer whose every decision is kept (for the blend-weight figure)."""

    def __init__(self, mixer) -> None:
        self.mixer = mixer
        self.actions: list[np.ndarray] = []

    def check_observation(self, spec, who: str = "") -> None:
        self.mixer.check_observation(spec, who)

    def act(self, ctx: np.ndarray) -> np.ndarray:
        a = self.mixer.act(ctx)
        self.actions.append(np.asarray(a[0], float).copy())
        return a


_PRECISION: dict[int, tuple[Policy, dict]] = {}


def tracking_precision(policy: Policy, clips: list[MotionClip]) -> dict[str, dict[str, float]]:
    """`contact_precision`, measured once per tracker (every row has the same one; the policy is kept,
    so its id is not reused). Warmed before rows are forked, the children inherit it."""
    cached = _PRECISION.get(id(policy))
    if cached is None or cached[0] is not policy:
        cached = _PRECISION[id(policy)] = (policy, contact_precision(policy, clips))
    return cached[1]


def evaluate_controller(
    name: str,
    policy: Policy,
    library: StrokeLibrary,
    clips: list[MotionClip],
    balls: int,
    hard_balls: int,
    seed: int,
    ball_policy: Policy | None = None,
    mixer: Policy | None = None,
    skills: str = "commanded",
    transition: str = "blend",
    disc: TestDiscriminators | None = None,
) -> dict:
    """One row of the report: the drill on both distributions with this controller set-up (see
    sim_backend.skill.controller.SkillController for `skills`, `transition` and `mixer`); `disc`: the test
    discriminators of `clips`, fitted here when not given."""
    disc = disc or TestDiscriminators(clips)
    logged = _Logged(mixer) if mixer is not None else None

    def make(group, physics):
        c = SkillController(policy, library, physics, 0, group.world.players[0], 0.0, skills=skills,
                            transition=transition, mixer=logged)  # fmt: skip
        c.ball_policy = ball_policy
        return c

    out = {
        "name": name,
        "bundle": policy.manifest.get("name"),
        "ball_control": "learned residual" if ball_policy is not None else "analytic",
        "skills": skills,
        "transition": transition,
        # Provenance as the bundles recorded it, with commands written portably (python -m training ...).
        "mixer": portable(mixer.manifest.get("provenance")) if mixer is not None else None,
        "provenance": portable(policy.manifest.get("provenance", {})),
        "ball_control_provenance": portable(ball_policy.manifest.get("provenance"))
        if ball_policy is not None
        else None,
    }
    for key, spec, n in (("training_balls", LaunchSpec(), balls), ("hard_balls", HARD_LAUNCH, hard_balls)):
        start = time.perf_counter()
        result = run_drill(PlayerConfig(), make, n, spec, seed=seed)
        out[key] = summarize(result, clips, disc) | {"wall_s": round(time.perf_counter() - start, 1)}
        if logged is not None:
            out[key]["mixer_actions"] = [a.round(4).tolist() for a in logged.actions]
            logged.actions = []
    out["test_discriminator_train_accuracy"] = disc.train_accuracy
    out["tracking_precision"] = tracking_precision(policy, clips)
    return out


def blend_figure(actions: list[list[float]], path: Path, title: str = "") -> Path:
    """The paper's Figure 8: the mixer's mean blend weight phi (1 = universal) per joint group from 0.4 s
    before the planned contact to 0.2 s after, over the balls it decided."""
    from sim_backend.skill.mixer import MIXER_GROUPS, blend_weights
    from training.plots import plt, save_png  # (pyplot on the Agg backend)

    t = np.linspace(-0.4, 0.2, 61)
    phi = np.array(
        [[blend_weights(np.asarray(a), float(x)) for x in t] for a in actions]
    )  # (balls, t, groups)
    mean, std = phi.mean(0), phi.std(0)
    fig, ax = plt.subplots(figsize=(6.0, 3.4))
    for g, name in enumerate(MIXER_GROUPS):
        style = "-" if name in ("shoulder", "elbow", "wrist") else ":"
        (line,) = ax.plot(t, mean[:, g], style, label=name, linewidth=1.6)
        if style == "-":
            ax.fill_between(
                t, mean[:, g] - std[:, g], mean[:, g] + std[:, g], alpha=0.12, color=line.get_color()
            )
    ax.axvline(0.0, color="grey", linewidth=0.8)
    ax.set_ylim(0, 1)
    ax.set_xlabel("time from contact (s)")
    ax.set_ylabel("blend weight phi (1 = universal)")
    ax.set_title(title or f"mixer blend weights, mean over {len(actions)} balls", fontsize=10)
    ax.text(0.99, 0.97, "bands: one standard deviation over balls", transform=ax.transAxes, ha="right", va="top",
            fontsize=7, color="grey")  # fmt: skip
    ax.legend(fontsize=8, ncol=3)
    ax.grid(alpha=0.3)
    return save_png(fig, path)


def _fmt(v, digits=2) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    return f"{v:.{digits}f}"


def write_report(results: list[dict], out_dir: Path, notes: str = "") -> tuple[Path, Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    js = out_dir / "skills.json"
    md = out_dir / "skills.md"
    with atomic_write(js) as tmp:
        slim = [
            {
                **r,
                **{
                    k: {kk: vv for kk, vv in r[k].items() if kk != "mixer_actions"}
                    for k in ("training_balls", "hard_balls")
                },
            }
            for r in results
        ]
        tmp.write_text(json.dumps({"results": slim, "targets": TARGETS, "paper": PAPER}, indent=1) + "\n")
    lines = [
        "# Skill level: evaluation",
        "",
        "Made by `python -m training evaluate-skills` (training/evaluation/). Metrics as defined in",
        "training/evaluation/metrics.py; in brackets, the hard balls (sim_backend.ballistics.launcher.HARD_LAUNCH).",
        "",
        "| controller | balls | Avg hits | Avg landing error m | Skill accuracy | Discriminator score | Diversity score | paddle contacts | good returns |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        a, h = r["training_balls"], r["hard_balls"]
        lines.append(
            f"| {r['name']} | {a['balls']} ({h['balls']}) | {_fmt(a['avg_hits'])} ({_fmt(h['avg_hits'])}) | "
            f"{_fmt(a['avg_landing_error_m'])} ({_fmt(h['avg_landing_error_m'])}) | "
            f"{_fmt(a['skill_accuracy'])} ({_fmt(h['skill_accuracy'])}) | "
            f"{_fmt(a['discriminator_score'])} ({_fmt(h['discriminator_score'])}) | "
            f"{_fmt(a['diversity_score'])} ({_fmt(h['diversity_score'])}) | "
            f"{a['paddle_contacts']} ({h['paddle_contacts']}) | {a['good_returns']} ({h['good_returns']}) |"
        )
    lines += [
        f"| paper (Table 1) | – | {PAPER['avg_hits']} | {PAPER['avg_landing_error_m']} | {PAPER['skill_accuracy']} | "
        f"{PAPER['discriminator_score']} | {PAPER['diversity_score']} | – | – |",
        f"| target (issue) | ≥ 1000 | ≥ {TARGETS['avg_hits']:g} | ≤ {TARGETS['avg_landing_error_m']} | ≥ {TARGETS['skill_accuracy']} | – | – | – | – |",
        "",
        "Skill accuracy, discriminator and diversity scores are over the strokes that touched the ball",
        "(their count is the paddle-contacts column).",
        "",
        "## Outcomes of every ball",
        "",
    ]
    for r in results:
        for key in ("training_balls", "hard_balls"):
            o = r[key]["outcomes"]
            lines.append(
                f"- {r['name']}, {key.replace('_', ' ')}: "
                + ", ".join(f"{k} {v}" for k, v in sorted(o.items()))
            )
    lines += ["", "## Where the touched balls met the blade", ""]
    lines += [
        "The ball centre in the blade's plane at each paddle contact: centred (within "
        f"{CENTRED_M * 100:g} cm of the blade centre), off-centre, or at the edge (beyond the blade's "
        f"{PADDLE.blade_radius_m * 100:g} cm radius: the ball meets the rim); each band's good returns in "
        "brackets. Face error: for contacts on the face, the angle between the face and the nearest one "
        "that sends that ball within 5 cm of its target at the racket velocity the body had (impact model "
        "and flight predictor; median and 90th percentile, over the contacts where such a face was found "
        "within about 0.5 rad); the last column counts those contacts, every one a return had the face "
        "been that one. Training balls.",
        "",
        "| controller | contacts | blade offset median cm | centred | off-centre | edge | face error deg | good returns | face contacts a re-solved face returns |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        a = r["training_balls"]
        q = a.get("contact_quality")
        if not q:
            continue
        lines.append(
            f"| {r['name']} | {q['contacts']} | {_fmt(q['blade_offset_median_m'] * 100, 1)} | "
            f"{q['centred_contacts']} ({q['centred_good']}) | {q['off_centre_contacts']} ({q['off_centre_good']}) | "
            f"{q['edge_contacts']} ({q['edge_good']}) | {_fmt(q['face_error_median_deg'], 1)} ({_fmt(q['face_error_p90_deg'], 1)}) | "
            f"{a['good_returns']} | {q['good_if_face_resolved']} |"
        )
    lines += ["", "## Tracking precision of the imitation policy", ""]
    lines += [
        "Paddle error at each clip's contact frame, the clip tracked from its first frame (median over clips).",
        "",
    ]
    lines += [
        "| controller | skill | clips | reached contact | paddle error m | paddle velocity error m/s |",
        "|---|---|---|---|---|---|",
    ]
    shown = []
    for r in results:
        if r["tracking_precision"] in shown:  # (the same tracker as a row above)
            continue
        shown.append(r["tracking_precision"])
        for skill, t in r["tracking_precision"].items():
            lines.append(
                f"| {r['name']} | {skill} | {t['clips']} | {_fmt(t['reached_contact'])} | {_fmt(t['paddle_error_m'], 3)} | {_fmt(t['paddle_velocity_error_mps'])} |"
            )
    if notes:
        lines += ["", notes.strip()]
    with atomic_write(md) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return js, md
