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
from sim_backend.wbc.footsteps import FootStep, StepTiming

# The library of what this body performs (python -m training.motions feasible): the authored clips
# replayed on the whole-body controller and recorded, each at the fastest pace at which the body held it.
FEASIBLE_MOTIONS = DEFAULT_MOTIONS.parent / "motions_feasible"
FEASIBLE_GENERATOR = "training.motions.feasible"
_feasible: dict = {}


def is_feasible(stroke: Stroke) -> bool:
    """Whether the stroke was recorded from the body (the feasible library) rather than authored."""
    return stroke.clip.meta.get("generator", {}).get("name") == FEASIBLE_GENERATOR


# A reaching variation's name holds this (training.motions.feasible: forehand_drive_reach_NN): the contact
# 0.22 m to either side of where the skill's stance puts it, the feet where they are.
REACH_MARK = "_reach_"


def is_reach(stroke: Stroke) -> bool:
    """Whether the stroke is one of the feasible library's reaching variations."""
    return REACH_MARK in str(stroke.clip.meta.get("name", ""))


def without_reach(library: StrokeLibrary) -> StrokeLibrary:
    """`library` without its reaching variations."""
    strokes = {sk: [s for s in ss if not is_reach(s)] for sk, ss in library.strokes.items()}
    return StrokeLibrary(strokes, library.ready, library.config, library.footwork)


def split_reach(library: StrokeLibrary, keep: bool) -> tuple[StrokeLibrary, dict[str, list[Stroke]]]:
    """`library` without its reaching variations, and those per skill (none unless `keep`)."""
    reach = {sk: [s for s in ss if is_reach(s)] for sk, ss in library.strokes.items()} if keep else {}
    return without_reach(library), reach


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


def _step_offset(way: np.ndarray, ahead: np.ndarray, left: np.ndarray, timing: StepTiming, max_forward_m: float,
                 max_back_m: float, max_side_m: float) -> np.ndarray:  # fmt: skip
    """One step's move on the floor toward `way` (..., 2), within what this body was measured to stand
    (docs/wbc.md): forward steps longer than 0.15 m fell, back steps of 0.3 m and side steps of 0.35 m held."""
    fwd, side = way @ ahead, way @ left
    d = (np.clip(fwd, -max_back_m, max_forward_m)[..., None] * ahead
         + np.clip(side, -max_side_m, max_side_m)[..., None] * left)  # fmt: skip
    length = np.sqrt(np.sum(d * d, axis=-1))
    return np.where(
        (length > timing.max_step_m)[..., None],
        d * (timing.max_step_m / np.maximum(length, 1e-12))[..., None],
        d,
    )


def _widened(
    end: np.ndarray, other: np.ndarray, foot: int, left: np.ndarray, min_width_m: float
) -> np.ndarray:
    """`end` (..., 2) of `foot` kept `min_width_m` beside `other` (the left foot left of the right one)."""
    sign = 1.0 if foot == 1 else -1.0
    gap = sign * ((end - other) @ left)
    return end + np.where(gap < min_width_m, sign * (min_width_m - gap), 0.0)[..., None] * left


def reach_steps(feet_now: np.ndarray, feet_goal: np.ndarray, t_start_s: float, t_done_s: float,
                facing_yaw: float, timing: StepTiming = StepTiming(), min_width_m: float = 0.22,
                max_forward_m: float = 0.15, max_back_m: float = 0.3, max_side_m: float = 0.35,
                ) -> tuple[list[FootStep], np.ndarray]:  # fmt: skip
    """Steps from `feet_now` toward `feet_goal` (2, 3: right, left sole centres) from `t_start_s`, landed
    by `t_done_s - settle_s`, as many as fit: in rounds, each foot that still must move more than
    `min_move_m` once per round, the lead foot first (the right one for a move to the right), at most
    `steps_per_foot` rounds (a shuffle: right, left, right, left for a long way to the right), each step
    within the body's measured step (`_step_offset`). Returns the steps and where the feet end. The feet
    stay at least `min_width_m` apart sideways (facing frame)."""
    feet_now = np.asarray(feet_now, float)
    feet_goal = np.asarray(feet_goal, float)
    left = np.array([-np.sin(facing_yaw), np.cos(facing_yaw)])  # the player's left on the floor
    ahead = np.array([np.cos(facing_yaw), np.sin(facing_yaw)])
    move = (feet_goal - feet_now)[:, 0:2].mean(axis=0)
    lead = feet_now[:, 0:2] @ move  # how far each foot is along the move
    first = 1 if lead[1] > lead[0] else 0
    fit = timing.fit(t_start_s, t_done_s)
    where = feet_now.copy()
    steps: list[FootStep] = []
    t = t_start_s
    for _ in range(timing.steps_per_foot):
        for f in (first, 1 - first):
            way = feet_goal[f, 0:2] - where[f, 0:2]
            if len(steps) >= fit or float(np.linalg.norm(way)) <= timing.min_move_m:
                continue
            end = where[f].copy()
            end[0:2] = _widened(
                where[f, 0:2] + _step_offset(way, ahead, left, timing, max_forward_m, max_back_m, max_side_m),
                where[1 - f, 0:2],
                f,
                left,
                min_width_m,
            )
            end[2] = feet_now[f, 2]
            shift = timing.shift_after(len(steps))
            t_lift = t + shift
            t_land = t_lift + timing.swing_s
            steps.append(FootStep(f, t_lift, t_land, where[f].copy(), end, timing.lift_m, shift))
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
    goal = np.asarray(goals, float)[:, :, 0:2]
    n = len(goal)
    move = (goal - now).mean(axis=1)  # (n, 2)
    lead = move @ now.T  # (n, 2): how far each foot is along the move
    first = (lead[:, 1] > lead[:, 0]).astype(int)  # the lead foot (the right one on a tie)
    fit = timing.fit(t_start_s, t_done_s)
    left = np.array([-np.sin(facing_yaw), np.cos(facing_yaw)])
    ahead = np.array([np.cos(facing_yaw), np.sin(facing_yaw)])
    rows = np.arange(n)
    where = np.broadcast_to(now, (n, 2, 2)).copy()
    count = np.zeros(n, int)
    for _ in range(timing.steps_per_foot):
        for slot in (0, 1):
            foot = first if slot == 0 else 1 - first
            way = goal[rows, foot] - where[rows, foot]  # (n, 2)
            go = (np.sqrt(np.sum(way * way, axis=1)) > timing.min_move_m) & (count < fit)
            step = where[rows, foot] + _step_offset(
                way, ahead, left, timing, max_forward_m, max_back_m, max_side_m
            )
            for f in (0, 1):
                sel = go & (foot == f)
                where[sel, f] = _widened(step[sel], where[sel, 1 - f], f, left, min_width_m)
            count += go
    return where


def com_drop(feet: np.ndarray, clip_feet: np.ndarray, facing_yaw: float, per_m: float) -> np.ndarray:
    """(0, 0, -dz): the centre of mass lowered `per_m` per metre the feet stand further apart front to
    back than the clip has them (beyond 5 cm), so that the rear leg is not stretched straight (a straight
    leg's foot chatters and slides: measured, forward steps over 0.15 m fell at the clip's height)."""
    ahead = np.array([np.cos(facing_yaw), np.sin(facing_yaw)])
    stagger = abs(float((feet[0, 0:2] - feet[1, 0:2]) @ ahead))
    clip = abs(float((clip_feet[0, 0:2] - clip_feet[1, 0:2]) @ ahead))
    return np.array([0.0, 0.0, -per_m * max(0.0, stagger - clip - 0.05)])
