"""The five table-tennis skills of the paper: names, labels, one-hot size, and how a floating paddle plays
each (ball speed, arc).

The one source of the skill table: the runtime, training, bundles and the add-on's menus read it. Pure
Python (no MuJoCo, no numpy), so Blender's UI process imports it too.
"""

from __future__ import annotations

from dataclasses import dataclass

SKILLS = ("forehand_drive", "forehand_push", "forehand_smash", "backhand_drive", "backhand_push")
# The size of every skill one-hot (observations, bundles' specs, the strategy's action).
NUM_SKILLS = len(SKILLS)
# What the add-on's menus show for each skill: (label, description).
SKILL_LABELS = {
    "forehand_drive": ("Forehand drive", "A long topspin stroke on the forehand side"),
    "forehand_push": ("Forehand push", "A short, slow return with an open face"),
    "forehand_smash": ("Forehand smash", "A high contact with the largest swing"),
    "backhand_drive": ("Backhand drive", "A drive played in front of the body"),
    "backhand_push": ("Backhand push", "A short backhand return"),
}


@dataclass(frozen=True)
class SkillStyle:
    """Outgoing-ball envelope of a skill for the analytic planner."""

    flight_time_range_s: tuple[float, float]
    max_ball_speed_mps: float
    forehand: bool


SKILL_STYLES = {
    "forehand_drive": SkillStyle((0.40, 0.95), 16.0, True),
    "forehand_push": SkillStyle((0.70, 1.30), 6.0, True),
    "forehand_smash": SkillStyle((0.25, 0.70), 28.0, True),
    "backhand_drive": SkillStyle((0.40, 0.95), 14.0, False),
    "backhand_push": SkillStyle((0.70, 1.30), 6.0, False),
}


def skill_words(name: str) -> str:
    """A skill's name in a sentence: "forehand drive"."""
    return SKILL_LABELS[name][0].lower()


def check_skill(name: str) -> str:
    """The skill name if known; a ValueError naming the known skills otherwise."""
    if name not in SKILL_STYLES:
        raise ValueError(f"unknown skill {name!r}; known skills: {', '.join(SKILLS)}")
    return name
