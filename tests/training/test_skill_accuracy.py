"""Skill accuracy (training.evaluation.metrics.skill_accuracy) and whether the whole-body player played the
commanded skill (training.evaluation.wbc_row.skill_played), on strokes whose answers are known by
construction: a reference clip's own contact state, labelled with its skill or with another."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim_backend.ballistics.flight import BallState
from sim_backend.skill.motion_clip import load_clip
from sim_backend.wbc.stance import FEASIBLE_MOTIONS
from training.drill import StrokeRecord
from training.evaluation.metrics import skill_accuracy
from training.evaluation.wbc_row import skill_played


def _clips(directory):
    manifest = json.loads((directory / "manifest.json").read_text())
    return [c for c in (load_clip(directory / e["file"]) for e in manifest["clips"]) if c.contact_frame >= 0]


def _as_stroke(clip, skill: str) -> StrokeRecord:
    """A drill record whose body at the contact is the clip's at its contact frame."""
    f = clip.contact_frame
    rec = StrokeRecord(skill, (0.8, 0.0), True, hit=True)
    rec.contact_root = np.asarray(clip.qpos[f, 0:7], float)
    rec.contact_paddle = (
        np.asarray(clip.paddle_pos[f]),
        np.asarray(clip.paddle_quat[f]),
        np.asarray(clip.paddle_vel[f]),
    )
    return rec


@pytest.fixture(scope="module")
def feasible():
    return _clips(FEASIBLE_MOTIONS)


def test_the_clips_own_contact_states_are_named_their_skills_and_a_wrong_label_never_counts(feasible):
    # Every fourth clip of the library (one in four variations of each skill), held out of the fit.
    held = feasible[::4]
    fitted = [c for i, c in enumerate(feasible) if i % 4]
    assert {c.skill for c in held} == {c.skill for c in feasible}  # every skill among the held-out
    assert skill_accuracy([_as_stroke(c, c.skill) for c in held], fitted) == 1.0
    other = {"forehand_drive": "backhand_push", "backhand_push": "forehand_drive", "forehand_push": "backhand_drive",
             "backhand_drive": "forehand_push", "forehand_smash": "backhand_push"}  # fmt: skip
    assert skill_accuracy([_as_stroke(c, other[c.skill]) for c in held], fitted) == 0.0
    # Half right, half wrong: one half.
    mixed = [_as_stroke(c, c.skill if i % 2 else other[c.skill]) for i, c in enumerate(held[:10])]
    assert skill_accuracy(mixed, fitted) == pytest.approx(0.5)
    assert np.isnan(skill_accuracy([], fitted))


def _touched(skill: str, t: float) -> StrokeRecord:
    rec = StrokeRecord(skill, (0.8, 0.0), True, hit=True)
    rec.contact_ball = BallState(t, (-1.5, 0.0, 0.9), (-4.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    return rec


def test_the_played_skill_is_the_one_scheduled_for_the_contact_nearest_in_time():
    contacts = [{"t_s": 1.000, "skill": "forehand_drive"}, {"t_s": 2.500, "skill": "backhand_push"},
                {"t_s": 4.000, "skill": "forehand_push"}]  # fmt: skip
    strokes = [
        _touched("forehand_drive", 1.004),  # played as commanded (the ball met the paddle a step later)
        _touched("forehand_drive", 2.490),  # commanded forehand, the player scheduled a backhand push
        _touched("forehand_push", 3.950),  # 50 ms from any scheduled contact: not the stroke it scheduled
        StrokeRecord("backhand_drive", (0.8, 0.0), True),  # missed: not counted
    ]
    assert skill_played(strokes, contacts) == pytest.approx(1 / 3)
    assert np.isnan(skill_played(strokes[3:], contacts))
