"""The skill level's metrics (the paper's Table 1), computed on drill strokes (training.drill).

- Skill accuracy: the nearest-centroid skill classifier of the motion library
  (training.motions.classifier), fitted on the reference clips only, names the commanded skill from
  the simulated paddle state at contact (paddle position from the pelvis, face normal and velocity,
  in the heading frame). The reference clips are those the controller plays: the authored library
  for the learned rows (what they were trained on), the feasible library (presets/motions_feasible,
  the strokes recorded from the body) for the whole-body controller, whose row also gives the
  accuracy against the authored clips (`skill_accuracy_authored`). The two libraries' contact states
  differ by more than the classifier's spread in places (the feasible forehand drive's face turned
  2.4 standard deviations of the authored clips' left of theirs, its smash 4.8 m/s slower).
- Discriminator score (our reading of Eq. 10): one test discriminator per skill
  (training.motions.discriminators), trained apart from every policy on the reference clips alone
  (that skill's clips positive, all other stroke clips negative): an L2-regularised logistic
  regression on the joint angles at seven instants from 0.4 s before the contact to 0.2 s after.
  Held out (4-fold over the clips), reference clips of the right skill score 3.59 on average and
  those of other skills 0.03: a score near 3.6 means "as that skill's reference clips". The score of
  a stroke is -log(1 - D) of its commanded skill's discriminator, averaged over strokes that touched
  the ball.
- Diversity score (our reading of Eq. 11): the mean pairwise distance between those same 217-number
  motion descriptors of strokes of one commanded skill, averaged over skills.
- Avg hits: good returns per drill episode; landing error: distance from the target of the good
  returns' landing points.
- Contact quality (`contact_quality`, not one of the paper's metrics): where on the blade the touched
  balls met the paddle, and how far the face was from the one that would have sent each ball to its
  target at the racket velocity the body had (the impact model and flight predictor of
  sim_backend.ballistics.racket and sim_backend.ballistics.flight), with the returns a re-solved face would have made.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sim_backend.ballistics.flight import BallState, landing, on_table
from sim_backend.ballistics.planner import RacketPlanner
from sim_backend.ballistics.racket import hit as racket_hit
from sim_backend.skill.catalog import SKILLS
from sim_backend.skill.motion_clip import MotionClip, paddle_normal
from sim_backend.world.dimensions import PADDLE
from sim_backend.world.physics import BallPhysics
from training.drill import DrillResult, StrokeRecord
from training.motions.classifier import NearestCentroid, contact_features
from training.motions.discriminators import TestDiscriminators, descriptor


def stroke_contact_features(rec: StrokeRecord) -> np.ndarray:
    """The classifier's 9 contact features from a simulated stroke (as contact_features of a clip)."""
    root = rec.contact_root
    pos, quat, vel = rec.contact_paddle
    w, x, y, z = root[3:7]
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    c, s = math.cos(-yaw), math.sin(-yaw)
    heading = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.concatenate([heading @ (pos - root[0:3]), heading @ paddle_normal(quat), heading @ vel])


def skill_accuracy(strokes: Sequence[StrokeRecord], clips: Sequence[MotionClip]) -> float:
    """The fraction of `strokes` whose contact state the nearest-centroid classifier fitted on `clips`' contact
    frames names as the commanded skill (nan without strokes)."""
    if not strokes:
        return math.nan
    strokes_clips = [c for c in clips if c.contact_frame >= 0]
    classifier = NearestCentroid.fit(
        np.stack([contact_features(c) for c in strokes_clips]), [c.skill for c in strokes_clips]
    )
    predicted = classifier.predict(np.stack([stroke_contact_features(s) for s in strokes]))
    return float(np.mean([p == s.skill for p, s in zip(predicted, strokes, strict=True)]))


def summarize(result: DrillResult, clips: Sequence[MotionClip], discriminators: TestDiscriminators,
              classifier_clips: Sequence[MotionClip] | None = None) -> dict:  # fmt: skip
    """Table 1's metrics of `result`. The skill classifier is fitted on `classifier_clips` (the reference
    strokes the controller plays; default `clips`, those its discriminators are fitted on)."""
    strokes = result.strokes
    hit = [s for s in strokes if s.hit and s.window is not None]
    accuracy = skill_accuracy(hit, clips if classifier_clips is None else classifier_clips)
    disc = float(np.mean([discriminators.score(s.skill, s.window) for s in hit])) if hit else math.nan
    per_skill = []
    for skill in SKILLS:
        d = [descriptor(s.window) for s in hit if s.skill == skill]
        if len(d) >= 2:
            d = np.stack(d)
            dist = np.linalg.norm(d[:, None] - d[None], axis=2)
            per_skill.append(dist[np.triu_indices(len(d), 1)].mean())
    good = [s for s in strokes if s.good]
    outcomes: dict[str, int] = {}
    for s in strokes:
        outcomes[s.outcome] = outcomes.get(s.outcome, 0) + 1
    hits = result.hits_per_episode()
    return {
        "balls": len(strokes),
        "episodes": len(result.episodes),
        "avg_hits": float(np.mean(hits)) if hits else math.nan,
        "avg_landing_error_m": float(np.mean([s.landing_error_m for s in good])) if good else math.nan,
        "good_returns": len(good),
        "paddle_contacts": sum(s.hit for s in strokes),
        "skill_accuracy": accuracy,
        "skill_accuracy_strokes": len(hit),
        "discriminator_score": disc,
        "diversity_score": float(np.mean(per_skill)) if per_skill else math.nan,
        "outcomes": outcomes,
        "contact_quality": contact_quality(strokes),
    }


# Where on the blade: the ball centre within this of the blade centre ("centred"), or outside the
# blade's disc (the ball meets the rim: "edge").
CENTRED_M = 0.04


def lands_on_far_half(ball: BallState, normal, racket_vel, planner: RacketPlanner) -> bool:
    """Whether a ball struck by a racket with `normal` (toward the ball) moving at `racket_vel` clears
    the net and first comes down on the far half (x > 0: the drill's player is on side 0), by the
    impact model and flight predictor of `planner`'s physics."""
    physics = planner.physics
    imp = racket_hit(ball.vel, ball.spin, tuple(normal), tuple(racket_vel), physics.paddle_restitution,
                     physics.paddle_friction)  # fmt: skip
    land, clearance = landing(BallState(ball.t_s, ball.pos, imp.vel_out, imp.spin_out), aero=planner.aero)
    return land is not None and clearance > 0.0 and land.pos[0] > 0.0 and on_table(land.pos[0], land.pos[1])


def resolved_face(planner: RacketPlanner, ball: BallState, racket_vel, target_xy, normal,
                  tolerance_m: float = 0.05, tilt_rad: float = 0.25) -> np.ndarray | None:  # fmt: skip
    """The racket normal nearest `normal` with which a racket moving at `racket_vel` sends `ball` to
    land within `tolerance_m` of `target_xy` (None if none is found): `RacketPlanner.face_for_swing` from
    `normal`, and where that does not converge (a start that does not clear the net stops it), from
    starts tilted `tilt_rad` around it in azimuth and elevation."""
    n0 = np.asarray(normal, float) / np.linalg.norm(normal)
    az0, el0 = math.atan2(n0[1], n0[0]), math.asin(float(np.clip(n0[2], -1.0, 1.0)))
    starts = [(0.0, 0.0)] + [(da, de) for da in (-1, 0, 1) for de in (-1, 0, 1) if da or de]
    best = None
    for da, de in starts:
        az, el = az0 + da * tilt_rad, el0 + de * tilt_rad
        start = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
        want, miss = planner.face_for_swing(ball, tuple(racket_vel), target_xy, start)
        if miss <= tolerance_m:
            want = np.asarray(want, float)
            if best is None or np.dot(want, n0) > np.dot(best, n0):
                best = want
            if da == 0 and de == 0:
                break
    return best


def contact_quality(strokes: Sequence[StrokeRecord], physics: BallPhysics = BallPhysics()) -> dict:
    """Where the touched balls met the blade and how the face was (see the module docstring).

    Contacts fall in three bands of the ball centre's distance from the blade centre in the blade's
    plane: centred (< `CENTRED_M`), off-centre (up to the blade radius) and edge (beyond it); each
    band's count and good returns. For face contacts (centred and off-centre) the face error is the
    angle between the contact normal and the face re-solved for the ball and the racket velocity at
    the contact (`RacketPlanner.face_for_swing`); `good_if_face_resolved` counts the face contacts that
    face would have returned (the same impact model replayed)."""
    planner = RacketPlanner(physics)
    touched = [s for s in strokes if s.hit and s.contact_blade is not None]
    bands = {"centred": [0, 0], "off_centre": [0, 0], "edge": [0, 0]}
    face_err, radial, replay_good, unsolved = [], [], 0, 0
    for s in touched:
        r = math.hypot(s.contact_blade[0], s.contact_blade[1])
        radial.append(r)
        band = "centred" if r < CENTRED_M else ("off_centre" if r <= PADDLE.blade_radius_m else "edge")
        bands[band][0] += 1
        bands[band][1] += int(s.good)
        if band == "edge":
            continue
        n = np.asarray(s.contact_normal, float)
        want = resolved_face(planner, s.contact_ball, s.contact_racket_vel, s.target_xy, n)
        if want is None:
            unsolved += 1
            continue
        face_err.append(math.degrees(math.acos(float(np.clip(np.dot(n, want), -1.0, 1.0)))))
        replay_good += lands_on_far_half(s.contact_ball, want, s.contact_racket_vel, planner)
    return {
        "contacts": len(touched),
        "blade_offset_median_m": float(np.median(radial)) if radial else math.nan,
        **{f"{k}_contacts": v[0] for k, v in bands.items()},
        **{f"{k}_good": v[1] for k, v in bands.items()},
        "face_error_median_deg": float(np.median(face_err)) if face_err else math.nan,
        "face_error_p90_deg": float(np.percentile(face_err, 90)) if face_err else math.nan,
        "good_if_face_resolved": int(replay_good),
        "face_unsolved": unsolved,
    }
