"""The whole-body controller's row of the skill report: the same drill, balls and metrics as the learned
rows (training.evaluation.report), played by sim_backend.wbc.player.WholeBodyPlayer on motor actuators,
plus what only it reports: the paddle against its goal at the exact planned contact step, falls, and
the QP's fallbacks."""

from __future__ import annotations

import time

import numpy as np

from sim_backend.ballistics.launcher import HARD_LAUNCH, LaunchSpec
from sim_backend.skill.motion_clip import MotionClip
from sim_backend.skill.reference import StrokeLibrary
from sim_backend.wbc.player import WbcPlayerConfig, WholeBodyPlayer
from sim_backend.world.humanoid import PlayerConfig
from training.drill import run_drill
from training.evaluation.metrics import skill_accuracy, summarize
from training.motions.discriminators import TestDiscriminators

ROW_WBC = "whole-body controller"


def contact_step_quality(contacts: list[dict]) -> dict:
    """Medians (and 90th percentiles) of the paddle against its goal at the planned contact steps."""
    if not contacts:
        return {"strokes": 0}
    out: dict = {"strokes": len(contacts)}
    for key in ("pos_error_m", "face_error_deg", "vel_error_mps", "stance_offset_m"):
        v = np.array([c[key] for c in contacts], float)
        out[key] = {"median": round(float(np.median(v)), 4), "p90": round(float(np.percentile(v, 90)), 4)}
    out["by_skill"] = {
        sk: {
            "strokes": sum(c["skill"] == sk for c in contacts),
            "pos_error_m": round(
                float(np.median([c["pos_error_m"] for c in contacts if c["skill"] == sk])), 4
            ),
            "face_error_deg": round(
                float(np.median([c["face_error_deg"] for c in contacts if c["skill"] == sk])), 2
            ),
        }
        for sk in sorted({c["skill"] for c in contacts})
    }
    return out


def skill_played(strokes: list, contacts: list[dict]) -> float:
    """The fraction of the strokes that touched the ball played with the commanded skill (the stroke the
    player scheduled for that contact: its contact record within 30 ms of the ball's contact)."""
    times = np.array([c["t_s"] for c in contacts], float)
    same = []
    for s in strokes:
        if not s.hit or s.contact_ball is None or not len(times):
            continue
        i = int(np.argmin(np.abs(times - s.contact_ball.t_s)))
        same.append(abs(times[i] - s.contact_ball.t_s) <= 0.03 and contacts[i]["skill"] == s.skill)
    return float(np.mean(same)) if same else float("nan")


def evaluate_wbc(library: StrokeLibrary, clips: list[MotionClip], balls: int, hard_balls: int, seed: int,
                 disc: TestDiscriminators | None = None, config: WbcPlayerConfig = WbcPlayerConfig()) -> dict:  # fmt: skip
    """The row: both ball distributions, `seed` as the learned rows use it (the same balls)."""
    disc = disc or TestDiscriminators(clips)
    out: dict = {"name": ROW_WBC, "bundle": None, "ball_control": "analytic (stance choice for the feet)",
                 "skills": "commanded", "transition": "footsteps", "mixer": None, "provenance": {},
                 "ball_control_provenance": None}  # fmt: skip
    for key, spec, n in (("training_balls", LaunchSpec(), balls), ("hard_balls", HARD_LAUNCH, hard_balls)):
        players: list[WholeBodyPlayer] = []

        def make(group, physics, players=players):
            players.append(
                WholeBodyPlayer(group.model, group.world.players[0], library, physics, 0, 0.0, config)
            )
            return players[-1]  # noqa: B023 (bound by the default argument)

        start = time.perf_counter()
        result = run_drill(PlayerConfig(), make, n, spec, seed=seed, motors=True)
        wall = time.perf_counter() - start
        pl = players[0]
        played = [st.clip for ss in pl.library.strokes.values() for st in ss]  # the strokes it plays
        hit = [s for s in result.strokes if s.hit and s.window is not None]  # what the accuracies count
        out[key] = summarize(result, clips, disc, classifier_clips=played) | {
            "skill_accuracy_authored": skill_accuracy(hit, clips),
            "skill_played": skill_played(hit, pl.contacts),
            "wall_s": round(wall, 1),
            "falls": sum(s.fell for s in result.strokes),
            "contact_step": contact_step_quality(pl.contacts),
            "qp_failures": pl.body.failures,
            "events": pl.events[:20],
        }
    out["test_discriminator_train_accuracy"] = disc.train_accuracy
    out["tracking_precision"] = {}
    return out
