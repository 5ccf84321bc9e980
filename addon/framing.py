"""Camera framing (numpy only): where a camera looking a given way must stand for a set of points to fill
its frame, and which points of a recording a framing preset keeps in view.

A camera looking along `forward` (its right axis horizontal) sees a point p at depth d = forward . (p - c)
inside its frame when |right . (p - c)| <= tan_h d and |up . (p - c)| <= tan_v d. For a fixed direction
those are linear in the camera position c, and the closest c that keeps every point in has a closed form
(`place`): per axis, the frustum's two edges each pass through the point that bounds them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MARGIN = 0.06  # of the half frame, on every side, left clear of the outermost point
BODY_PAD_M = 0.16  # beyond a body's origin: the skin, the head's top, the feet's soles
PADDLE_PAD_M = 0.13  # beyond a paddle's origin: blade and handle
BALL_PAD_M = 0.05
DEAD_BALL_S = 0.3  # after a rally ends the ball stays in the framing this long (then it may leave)


@dataclass(frozen=True)
class View:
    """A framing preset: which way the camera looks and through what lens (the distance is computed)."""

    label: str
    lens_mm: float
    elevation_deg: float  # how far below the horizon it looks
    azimuth_deg: tuple[float, float]  # the direction it looks, from +x toward +y: per player (see `VIEWS`)


# SIDE: from the -y side; the two azimuths alternate point by point, 15 degrees either side of square, so
# each cut between points turns the view by 30 degrees (a cut, not a jump cut). SERVER: from behind the
# point's server (azimuth per server). PLAYER: from in front of and beside the chosen player.
VIEWS: dict[str, View] = {
    "SIDE": View("Broadcast side view", 45.0, 14.0, (75.0, 105.0)),
    "SERVER": View("Behind the server", 35.0, 13.0, (0.0, 180.0)),
    "PLAYER": View("Close on a player", 50.0, 8.0, (118.0, 62.0)),
}


def basis(azimuth_deg: float, elevation_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The camera's right, up and forward axes (world), looking `azimuth_deg` round and `elevation_deg` down."""
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    forward = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), -math.sin(e)])
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    return right, np.cross(right, forward), forward


def camera_matrix(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """The camera object's world rotation (Blender cameras look along local -z, local +y up)."""
    right, up, forward = basis(azimuth_deg, elevation_deg)
    return np.column_stack([right, up, -forward])


def half_tangents(lens_mm: float, sensor_mm: float, aspect: float) -> tuple[float, float]:
    """tan of half the horizontal and vertical field of view: a horizontal sensor fit, `aspect` = width / height."""
    tan_h = sensor_mm / (2.0 * lens_mm)
    return tan_h, tan_h / aspect


def padded(points: np.ndarray, pad_m: float | np.ndarray, right: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Each point and its four neighbours `pad_m` away along the camera's right and up axes."""
    pts = np.asarray(points, float).reshape(-1, 3)
    pad = np.broadcast_to(np.asarray(pad_m, float), (len(pts),))[:, None]
    return np.concatenate([pts, pts + pad * right, pts - pad * right, pts + pad * up, pts - pad * up])


def place(points: np.ndarray, right: np.ndarray, up: np.ndarray, forward: np.ndarray, tan_h: float,
          tan_v: float) -> np.ndarray:  # fmt: skip
    """The closest camera position, looking along `forward`, that has every point in its frame (each
    half-tangent shrunk by MARGIN)."""
    th, tv = tan_h * (1.0 - MARGIN), tan_v * (1.0 - MARGIN)
    p = np.asarray(points, float).reshape(-1, 3)
    pr, pu, pd = p @ right, p @ up, p @ forward
    depth = []
    centre = []
    for coord, t in ((pr, th), (pu, tv)):
        low, high = np.max(coord - t * pd), np.min(coord + t * pd)  # c - t c_d >= low, c + t c_d <= high
        depth.append((high - low) / (2.0 * t))
        centre.append((high + low) / 2.0)
    cd = min(depth)
    return centre[0] * right + centre[1] * up + cd * forward


def rally_ends(rec) -> list[float]:
    """The times rallies ended (point, let, void), in order."""
    return [float(e["t"]) for e in rec.events if e["kind"] in ("point", "let", "void")]


def player_points(rec, player: int, samples: np.ndarray) -> tuple[np.ndarray, float]:
    """What of `player` must be seen at `samples`: a body's origins (a humanoid's), else its paddle."""
    info = rec.meta["players"][player]
    if info["body_names"]:
        n = len(info["body_names"])
        return rec.body_pos[player][samples, :n].reshape(-1, 3), BODY_PAD_M
    return rec.paddle_pos[player][samples], PADDLE_PAD_M


def ball_in_play(rec, samples: np.ndarray) -> np.ndarray:
    """Of `samples`, those but the dead ball's: from DEAD_BALL_S after a rally ended to the next serve."""
    t = rec.time[samples]
    keep = np.ones(len(t), bool)
    serves = [float(e["t"]) for e in rec.events if e["kind"] == "serve"]
    for end in rally_ends(rec):
        after = [s for s in serves if s > end]
        keep &= ~((t > end + DEAD_BALL_S) & (t < (after[0] if after else np.inf)))
    return samples[keep]


def table_corners(rec) -> np.ndarray:
    table = rec.meta["arena"]["table"]
    hx, hy, z = float(table["length_m"]) / 2, float(table["width_m"]) / 2, float(table["surface_z_m"])
    return np.array([[sx * hx, sy * hy, z] for sx in (-1, 1) for sy in (-1, 1)])


def server_of(rec, samples: np.ndarray) -> int:
    """Who serves in the point of `samples` (the first server when it has no serve)."""
    t0, t1 = rec.time[samples[0]], rec.time[samples[-1]]
    serves = [e for e in rec.events if e["kind"] == "serve" and t0 - 1e-6 <= e["t"] <= t1 + 1e-6]
    if serves:
        return int(serves[0]["player"])
    return int(rec.meta.get("settings", {}).get("first_server", 0))


def view_points(rec, view: str, samples: np.ndarray, index: int, player: int = 0) -> tuple[np.ndarray, float]:
    """The points (padded) a preset keeps in frame over one point's `samples`, and the azimuth it looks from.

    SIDE and SERVER: both players, the ball in play and the table; PLAYER: `player` and the ball while
    it is in play on that player's half. `index` is the point's number (SIDE alternates its angle)."""
    spec = VIEWS[view]
    if view == "SIDE":
        azimuth = spec.azimuth_deg[index % 2]
    elif view == "SERVER":
        azimuth = spec.azimuth_deg[server_of(rec, samples)]
    else:
        azimuth = spec.azimuth_deg[player]
    right, up, _ = basis(azimuth, spec.elevation_deg)
    ball = rec.ball_pos[ball_in_play(rec, samples)]
    groups = []
    if view == "PLAYER":
        side = -1.0 if player == 0 else 1.0
        groups.append(player_points(rec, player, samples))
        groups.append((ball[ball[:, 0] * side > 0], BALL_PAD_M))
    else:
        groups += [player_points(rec, p, samples) for p in range(rec.n_players)]
        groups += [(ball, BALL_PAD_M), (table_corners(rec), 0.0)]
    pts = np.concatenate([padded(p, pad, right, up) for p, pad in groups if len(p)])
    return pts, azimuth


def frame_view(rec, view: str, samples: np.ndarray, index: int, aspect: float, sensor_mm: float,
               player: int = 0) -> tuple[np.ndarray, float]:  # fmt: skip
    """Camera position and azimuth of preset `view` for one point's samples."""
    spec = VIEWS[view]
    pts, azimuth = view_points(rec, view, samples, index, player)
    right, up, forward = basis(azimuth, spec.elevation_deg)
    tan_h, tan_v = half_tangents(spec.lens_mm, sensor_mm, aspect)
    return place(pts, right, up, forward, tan_h, tan_v), azimuth


def default_points() -> np.ndarray:
    """Without a recording: the table and two standing players at their ends (a framing to start from)."""
    table = np.array([[sx * 1.37, sy * 0.7625, 0.76] for sx in (-1, 1) for sy in (-1, 1)])
    players = np.array([[sx * 2.2, sy * 0.4, z] for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, 1.8)])
    return np.concatenate([table, players])
