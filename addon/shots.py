"""Directed shots: each landing target is an Empty on the table's surface that the animator drags.

Simulate reads the empties' current x, y (props.shot_target_xy). A target off the table, too close
to the net or on the shooter's own half is reported (the rules are sim_backend's Shot.validate);
nothing is moved or deleted to fix it.
"""

from __future__ import annotations

import bpy

from . import props, scene_parts
from .backend import ensure_sim_backend

TARGET_ROLE = "shot_target"
# sim_backend refuses targets closer than this to the net (|x| < 5 cm).
NEAR_NET_M = 0.05
TARGET_SIZE_M = 0.06


def _table():
    ensure_sim_backend()
    from sim_backend.world.dimensions import TABLE

    return TABLE


def default_target(player: str) -> tuple[float, float]:
    """A landing point on the opponent's half of whoever plays (player 1 aims at negative x)."""
    return (-1.0, -0.3) if player == "1" else (1.0, 0.3)


def add_target(scene: bpy.types.Scene, shot: props.TTS_Shot) -> bpy.types.Object:
    """Make the shot's target empty at its stored target, on the table's surface (z locked there)."""
    empty = bpy.data.objects.new("TT Shot Target", None)
    empty.empty_display_type = "SPHERE"
    empty.empty_display_size = TARGET_SIZE_M
    empty.location = (shot.target[0], shot.target[1], _table().surface_z_m)
    empty.lock_location[2] = True  # dragging keeps it on the playing surface
    empty.show_name = True
    empty[scene_parts.ROLE] = TARGET_ROLE
    scene_parts.collection(scene, "Shots").objects.link(empty)
    shot.target_object = empty
    return empty


def target_in_scene(scene: bpy.types.Scene, shot: props.TTS_Shot) -> bool:
    obj = shot.target_object
    return obj is not None and scene.objects.get(obj.name) == obj


def shot_problem(shot: props.TTS_Shot) -> str | None:
    """Why the shot's target can't be played, or None."""
    table = _table()
    x, y = props.shot_target_xy(shot)
    if not (props.is_number(x) and props.is_number(y)):
        # The stored target is checked with the other settings (props.non_finite); this is its empty's.
        if shot.target_object is None:
            return None
        shown = ", ".join(props.value_text(v) for v in (x, y))
        return f"target empty {shot.target_object.name!r} is at x, y = {shown}; move it onto the table"
    where = f"target ({x:.2f}, {y:.2f}) m"
    if abs(x) > table.half_length_m or abs(y) > table.half_width_m:
        return f"{where} is off the table (|x| at most {table.half_length_m:.2f}, |y| at most {table.half_width_m:.3f})"
    if abs(x) < NEAR_NET_M:
        return f"{where} is on the net line (keep |x| at least {NEAR_NET_M:.2f} m)"
    if shot.player != "ANY" and (x < 0) == (shot.player == "0"):
        aim = "positive" if shot.player == "0" else "negative"
        return f"{where} is on player {shot.player}'s own half: player {shot.player} aims at {aim} x"
    if shot.hit == 1:
        return "hit 1 is the serve, which the shot list does not direct: 2 is the return of serve (0: the next stroke)"
    return None


def problems(settings: props.TTS_Settings) -> list[str]:
    """One line per shot that can't be played, named by its place in the list (1-based)."""
    out = []
    for i, shot in enumerate(settings.shots):
        why = shot_problem(shot)
        if why:
            out.append(f"Shot {i + 1}: {why}")
    return out


def sync_targets(settings: props.TTS_Settings) -> None:
    """Copy each empty's x, y into the stored target (kept if the empty is later deleted)."""
    for shot in settings.shots:
        if shot.target_object is not None:
            shot.target = props.shot_target_xy(shot)


RESULT_ICONS = {"as planned": "CHECKMARK", "another stroke": "INFO", "not on the far half": "ERROR",
                "not played": "CANCEL", "not sent": "CANCEL"}  # fmt: skip


def clear_results(settings: props.TTS_Settings) -> None:
    """Forget the last Simulate's results (a new one is starting: the old ones no longer apply)."""
    for shot in settings.shots:
        shot.result_status, shot.result = "", ""


def record_results(settings: props.TTS_Settings, events: list[dict]) -> tuple[int, int]:
    """Each shot's result in the last Simulate's recording `events` (sim_backend.match.shot_report); a shot
    the simulation was not given (its player does not play the shot list) says so. Returns (as planned,
    shots sent)."""
    ensure_sim_backend()
    from sim_backend.match.shot_report import AS_PLANNED, shot_report

    sent = props._sent_shots(settings)
    results = shot_report(events, sent)
    for shot in settings.shots:
        shot.result_status, shot.result = (
            "not sent",
            "not simulated: its player's strategy is not the shot list",
        )
    for shot, r in zip(sent, results, strict=True):
        shot.result_status, shot.result = r.status, r.text
    return sum(r.status == AS_PLANNED for r in results), len(sent)
