"""Where the feet go for a stroke, and in what time: the strokes at the pace this body can play them, and
the steps that move the feet toward a stroke's stance in the time a ball leaves.

A stroke clip's stance is its feet at its first frame (the clips never move a planted foot). The player
steps toward it, the lead foot first, each foot at most once per ball and at most `max_step_m`; what
does not fit in the time is left to the arm (the stance offset: the body plays the stroke where its
feet are, the paddle task reaches the rest in the contact window).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from sim_backend.skill.reference import DEFAULT_MOTIONS, Stroke, StrokeLibrary
from sim_backend.wbc.footsteps import FootStep, StepTiming, steps_needed

# The library of what this body performs (python -m training.motions feasible): the authored clips
# replayed on the whole-body controller and recorded, each at the fastest pace at which the body held it.
FEASIBLE_MOTIONS = DEFAULT_MOTIONS.parent / "motions_feasible"
FEASIBLE_GENERATOR = "training.motions.feasible"
_feasible: dict = {}


def is_feasible(stroke: Stroke) -> bool:
    """Whether the stroke was recorded from the body (the feasible library) rather than authored."""
    return stroke.clip.meta.get("generator", {}).get("name") == FEASIBLE_GENERATOR


def authored_shift(stroke: Stroke) -> np.ndarray:
    """Where the feasible library played the clip against where it was authored (pushes: further back)."""
    if not is_feasible(stroke):
        return np.zeros(3)
    return np.asarray(stroke.clip.meta["generator"]["params"]["shift_m"], float)


def whole_body_library(authored: StrokeLibrary, directory: str | Path = FEASIBLE_MOTIONS) -> StrokeLibrary:
    """The feasible library's strokes and ready stance for `authored`'s player; a skill with no feasible
    stroke keeps the authored strokes (played at the player's pace for it), and the footwork is the
    authored one. Without the feasible library: `authored` itself."""
    directory = Path(directory)
    if not (directory / "manifest.json").exists():
        return authored
    key = (str(directory), authored.config)
    if key not in _feasible:
        _feasible[key] = StrokeLibrary.load(directory, authored.config, complete=False)
    lib = _feasible[key]
    strokes = {sk: (lib.strokes.get(sk) or ss) for sk, ss in authored.strokes.items()}
    return StrokeLibrary(strokes, lib.ready, authored.config, authored.footwork)


def paced_stroke(stroke: Stroke, pace: float) -> Stroke:
    """`stroke` played at `pace` times its authored speed (< 1: slower; every velocity times `pace`)."""
    if pace == 1.0:
        return stroke
    clip = replace(
        stroke.clip, fps=stroke.clip.fps * pace, paddle_vel=np.asarray(stroke.clip.paddle_vel) * pace
    )
    return Stroke(clip, stroke.qvel * pace, stroke.contact_s / pace, stroke.contact_pos, stroke.contact_normal,
                  stroke.contact_vel * pace)  # fmt: skip


def paced_library(library: StrokeLibrary, paces: dict[str, float]) -> StrokeLibrary:
    """The library with each skill's authored strokes at its pace (skills not named keep theirs; strokes of
    the feasible library are already at the pace the body holds)."""
    strokes = {
        sk: [s if is_feasible(s) else paced_stroke(s, paces.get(sk, 1.0)) for s in ss]
        for sk, ss in library.strokes.items()
    }
    return StrokeLibrary(strokes, library.ready, library.config, library.footwork)


def reach_steps(feet_now: np.ndarray, feet_goal: np.ndarray, t_start_s: float, t_done_s: float,
                facing_yaw: float, timing: StepTiming = StepTiming(), min_width_m: float = 0.22,
                max_forward_m: float = 0.15, max_back_m: float = 0.3, max_side_m: float = 0.35,
                ) -> tuple[list[FootStep], np.ndarray]:  # fmt: skip
    """Steps from `feet_now` toward `feet_goal` (2, 3: right, left sole centres) from `t_start_s`, landed
    by `t_done_s - settle_s`: each foot that must move more than `min_move_m`, the lead foot first (the
    right one for a move to the right), each at most `max_step_m`, as many as fit. Returns the steps and
    where the feet end. The feet stay at least `min_width_m` apart sideways (facing frame)."""
    feet_now = np.asarray(feet_now, float)
    feet_goal = np.asarray(feet_goal, float)
    way = feet_goal[:, 0:2] - feet_now[:, 0:2]
    order = list(dict.fromkeys(steps_needed(feet_now, feet_goal, timing)))  # each foot once, lead first
    per_step = timing.shift_s + timing.swing_s
    fit = int(np.floor((t_done_s - timing.settle_s - t_start_s) / per_step + 1e-9))
    order = order[: max(fit, 0)]
    left = np.array([-np.sin(facing_yaw), np.cos(facing_yaw)])  # the player's left on the floor
    ahead = np.array([np.cos(facing_yaw), np.sin(facing_yaw)])
    where = feet_now.copy()
    steps = []
    t = t_start_s
    for f in order:
        # Each step within what this body was measured to stand (docs/wbc.md): forward steps longer than
        # 0.15 m fell, back steps of 0.3 m and side steps of 0.35 m held.
        fwd, side = float(way[f] @ ahead), float(way[f] @ left)
        d = (
            float(np.clip(fwd, -max_back_m, max_forward_m)) * ahead
            + float(np.clip(side, -max_side_m, max_side_m)) * left
        )
        n = float(np.linalg.norm(d))
        if n > timing.max_step_m:
            d = d * (timing.max_step_m / n)
        end = where[f].copy()
        end[0:2] += d
        end[2] = feet_now[f, 2]
        other = where[1 - f]
        # Keep the left foot left of the right one by `min_width_m`.
        sign = 1.0 if f == 1 else -1.0
        gap = sign * float((end[0:2] - other[0:2]) @ left)
        if gap < min_width_m:
            end[0:2] += sign * (min_width_m - gap) * left
        t_lift = t + timing.shift_s
        t_land = t_lift + timing.swing_s
        steps.append(FootStep(f, t_lift, t_land, where[f].copy(), end, timing.lift_m))
        where[f] = end
        t = t_land
    return steps, where


def reach_ends(feet_now: np.ndarray, goals: np.ndarray, t_start_s: float, t_done_s: np.ndarray,
               facing_yaw: float, timing: StepTiming = StepTiming(), min_width_m: float = 0.22,
               max_forward_m: float = 0.15, max_back_m: float = 0.3, max_side_m: float = 0.35,
               ) -> np.ndarray:  # fmt: skip
    """Where `reach_steps` leaves the feet, for many goals at once: `goals` (n, 2, 3), `t_done_s` (n,);
    returns the soles' (n, 2, 2) floor positions. The stroke chooser asks this of every variation at
    every ball instant (hundreds per ball), where one `reach_steps` per pair was most of its time."""
    now = np.asarray(feet_now, float)[:, 0:2]
    way = np.asarray(goals, float)[:, :, 0:2] - now  # (n, 2, 2)
    n = len(way)
    ways = np.sqrt(np.sum(way * way, axis=2))  # (n, 2)
    move = way.mean(axis=1)  # (n, 2)
    lead = move @ now.T  # (n, 2): how far each foot is along the move
    first = (lead[:, 1] > lead[:, 0]).astype(int)  # the lead foot (the right one on a tie, as argsort)
    rows = np.arange(n)
    moves_first = ways[rows, first] > timing.min_move_m
    moves_second = ways[rows, 1 - first] > timing.min_move_m
    fit = np.floor(
        (np.asarray(t_done_s, float) - timing.settle_s - t_start_s) / (timing.shift_s + timing.swing_s) + 1e-9
    )
    # The feet that step, in order: the lead foot if it must move, then the other.
    a = np.where(moves_first, first, np.where(moves_second, 1 - first, -1))
    a = np.where(fit >= 1, a, -1)
    b = np.where(moves_first & moves_second & (fit >= 2), 1 - first, -1)
    left = np.array([-np.sin(facing_yaw), np.cos(facing_yaw)])
    ahead = np.array([np.cos(facing_yaw), np.sin(facing_yaw)])
    fwd, side = way @ ahead, way @ left  # (n, 2)
    d = (np.clip(fwd, -max_back_m, max_forward_m)[..., None] * ahead
         + np.clip(side, -max_side_m, max_side_m)[..., None] * left)  # fmt: skip
    length = np.sqrt(np.sum(d * d, axis=2))
    d = np.where(
        (length > timing.max_step_m)[..., None],
        d * (timing.max_step_m / np.maximum(length, 1e-12))[..., None],
        d,
    )
    raw = now + d  # (n, 2, 2) each foot's end if it steps

    def widened(end: np.ndarray, other: np.ndarray, foot: int) -> np.ndarray:
        # The left foot kept left of the right one by `min_width_m`.
        sign = 1.0 if foot == 1 else -1.0
        gap = sign * ((end - other) @ left)
        return end + np.where(gap < min_width_m, sign * (min_width_m - gap), 0.0)[:, None] * left

    where = np.broadcast_to(now, (n, 2, 2)).copy()
    for foot in (0, 1):
        sel = a == foot
        where[sel, foot] = widened(raw[sel, foot], now[1 - foot][None, :], foot)
    for foot in (0, 1):
        sel = b == foot
        where[sel, foot] = widened(raw[sel, foot], where[sel, 1 - foot], foot)
    return where


def com_drop(feet: np.ndarray, clip_feet: np.ndarray, facing_yaw: float, per_m: float) -> np.ndarray:
    """(0, 0, -dz): the centre of mass lowered `per_m` per metre the feet stand further apart front to
    back than the clip has them (beyond 5 cm), so that the rear leg is not stretched straight (a straight
    leg's foot chatters and slides: measured, forward steps over 0.15 m fell at the clip's height)."""
    ahead = np.array([np.cos(facing_yaw), np.sin(facing_yaw)])
    stagger = abs(float((feet[0, 0:2] - feet[1, 0:2]) @ ahead))
    clip = abs(float((clip_feet[0, 0:2] - clip_feet[1, 0:2]) @ ahead))
    return np.array([0.0, 0.0, -per_m * max(0.0, stagger - clip - 0.05)])
