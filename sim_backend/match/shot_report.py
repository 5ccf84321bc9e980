"""Which of a match's listed shots were played as planned, which were not, and why: read from the
recording's events (each paddle hit names the shot list's place it played, the skill played and, where
the player played another, why; sim_backend.match.loop). Pure Python: the add-on reads it in Blender.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from sim_backend.skill.catalog import skill_words

# A hit's flight ends at the next of these (the ball is struck again, or the point is over).
_ENDS = ("hit", "point", "void", "let", "fault")

AS_PLANNED = "as planned"
OTHER_STROKE = "another stroke"
OFF_TABLE = "not on the far half"
NOT_PLAYED = "not played"


@dataclass(frozen=True)
class ShotResult:
    place: int  # in the shot list (0-based)
    status: str  # AS_PLANNED, OTHER_STROKE, OFF_TABLE or NOT_PLAYED
    text: str  # one line for the user
    played: str | None = None  # the skill played
    landing_error_m: float | None = None  # from the target, where the ball came down on the far half


def _flight(events: list[dict], i: int) -> tuple[str, list | None]:
    """Where the ball struck at events[i] went: ("far", pos) on the far half, ("own", pos) on the hitter's
        court, ("out", None) to the floor, ("net", None) into the net and no further, ("volleyed", None) struck
    again before it came down, ("void", reason) the point voided."""
    hitter = events[i]["player"]
    touched_net = False
    for e in events[i + 1 :]:
        kind = e["kind"]
        if kind == "bounce":
            return ("own" if e["side"] == hitter else "far"), e["pos"]
        if kind == "net":
            touched_net = True
        elif kind == "floor":
            return ("net" if touched_net else "out"), None
        elif kind == "void":
            return "void", e.get("reason")
        elif kind == "hit":
            return "volleyed", None
        elif kind in _ENDS:
            break
    return ("net" if touched_net else "out"), None


def shot_report(events: Sequence[dict], shots: Sequence) -> list[ShotResult]:
    """One result per listed shot (`shots`: the match's `Shot`s, in list order), from `events`."""
    events = list(events)
    hits = {
        e.get("shot"): k for k, e in enumerate(events) if e["kind"] == "hit" and e.get("shot") is not None
    }
    out = []
    for place, shot in enumerate(shots):
        k = hits.get(place)
        if k is None:
            out.append(ShotResult(place, NOT_PLAYED, "not played: the points ran out before its player "
                                  "struck a ball with it"))  # fmt: skip
            continue
        hit = events[k]
        played = hit.get("played") or hit.get("skill")
        where, pos = _flight(events, k)
        error = None
        if where == "far" and hit.get("target") is not None:
            error = math.hypot(pos[0] - hit["target"][0], pos[1] - hit["target"][1])
        landed = {
            "far": f"landed {error:.2f} m from the target" if error is not None else "landed on the far half",
            "own": "came down on its own court",
            "out": "went out",
            "net": "went into the net",
            "volleyed": "was struck again before it came down",
            "void": f"the point was voided ({pos})",
        }[where]
        if played != shot.skill:
            why = f" ({hit['why']})" if hit.get("why") else ""
            text = f"played as a {skill_words(played)} instead{why}; {landed}"
            status = OTHER_STROKE
        elif where == "far":
            text, status = f"played as planned; {landed}", AS_PLANNED
        else:
            text, status = f"played, but {landed}", OFF_TABLE
        if hit.get("spin_missed"):
            text += f"; without the {shot.spin}spin asked ({hit['spin_missed']})"
        out.append(ShotResult(place, status, f"t = {hit['t']:.2f} s: {text}", played, error))
    return out
