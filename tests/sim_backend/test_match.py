"""Simulated matches and rallies against hand-checkable rules, geometry and physics.

Every figure is computed here from the recording itself (events and frames), against numbers fixed
apart from the simulator: ITTF scoring and service order, the fault each event sequence must give,
the table height plus the ball radius, the blade's half thickness, the vacuum parabola between frames.
summary.py is not used. Run with `-s` to see the measured figures.

The full rally figure (200 rallies) is a separate, slower command:
    python -m sim_backend simulate --mode rally --points 200 --seed 0 --out rally.npz
    python -m sim_backend info rally.npz
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sim_backend.io.recording import load_recording, save_recording
from sim_backend.match.loop import simulate
from sim_backend.match.rules import FaultReason
from sim_backend.settings import MatchSettings, PlayerSpec, SettingsError, Shot
from sim_backend.world.ball_world import BallWorld

F = FaultReason
TABLE_Z = 0.76  # playing surface (ITTF)
HALF_LENGTH, HALF_WIDTH = 2.74 / 2, 1.525 / 2
R = 0.020  # ball radius
BLADE_HALF = 0.0052  # blade + rubbers half thickness (dimensions.PaddleDims)
BLADE_RADIUS = 0.076
CONTACT_Z = TABLE_Z + R
G = 9.81
SUBSTEP = 1.0 / 1200.0  # ball world step (BallPhysics default)
RALLY_ENDS = ("point", "let", "void")

# ~30 s on one core of the 2-core dev machine: 30 cooperative rallies at the default imprecision.
RALLY_SETTINGS = MatchSettings(mode="rally", points=30, seed=1)
# Imprecise players give short rallies, so that a best-of-3 reaches 10-10 and serves change every point.
NOISY = PlayerSpec(normal_noise_rad=0.08, speed_noise=0.05)
MATCH_SETTINGS = MatchSettings(mode="match", points=80, n_games=3, seed=0, players=(NOISY, NOISY))


def report(msg: str) -> None:
    print(f"\n[test_match] {msg}")


@pytest.fixture(scope="module")
def rally_rec():
    return simulate(RALLY_SETTINGS)


@pytest.fixture(scope="module")
def match_rec():
    return simulate(MATCH_SETTINGS)


RECORDINGS = {"rally": ("rally_rec", RALLY_SETTINGS), "match": ("match_rec", MATCH_SETTINGS)}


def split_rallies(events: list[dict]) -> list[tuple[dict, list[dict], dict]]:
    """(serve event, the events after it up to the rally end, the rally-end event) for each rally."""
    out, serve, body = [], None, []
    for e in events:
        if e["kind"] == "serve":
            assert serve is None, f"serve at {e['t']} before the previous rally ended"
            serve, body = e, []
        elif e["kind"] in RALLY_ENDS:
            assert serve is not None, f"{e['kind']} at {e['t']} outside a rally"
            out.append((serve, body, e))
            serve = None
        elif serve is not None:
            body.append(e)
        else:
            # Between a rally's end and the next serve the ball is dead: it may still bounce, roll, or meet
            # a paddle finishing its swing, but none of that belongs to a rally.
            assert e["kind"] in ("bounce", "net", "floor", "hit"), f"dead-ball {e['kind']} at {e['t']}"
    assert serve is None, "the recording ends inside a rally"
    return out


def landing_errors(rallies) -> tuple[list[float], int]:
    """For each hit with a target in a rally: distance from it of the next table bounce, if that bounce
    is on the opponent's half and comes before any other stroke or the rally's end; and how many
    targeted hits missed."""
    errors, missed = [], 0
    for _, body, _ in rallies:
        for i, hit in enumerate(body):
            if hit["kind"] != "hit" or hit["target"] is None:
                continue
            landed = None
            for e in body[i + 1 :]:
                if e["kind"] == "bounce":
                    if e["side"] == 1 - hit["player"]:
                        landed = math.dist(e["pos"][:2], hit["target"])
                    break
                if e["kind"] == "hit":
                    break
            if landed is None:
                missed += 1
            else:
                errors.append(landed)
    return errors, missed


# ---- rally quality ------------------------------------------------------------------------------------


def test_floating_players_sustain_long_accurate_rallies(rally_rec) -> None:
    rallies = split_rallies(rally_rec.events)
    decided = [(s, body) for s, body, end in rallies if end["kind"] == "point"]
    voids = sum(end["kind"] == "void" for _, _, end in rallies)
    lengths = [sum(e["kind"] == "hit" for e in body) for _, body in decided]
    in_rallies = sum(e["kind"] == "hit" for _, body, _ in rallies for e in body)
    dead_hits = len(rally_rec.events_of("hit")) - in_rallies
    errors, missed = landing_errors(rallies)
    mean_len, mean_err = float(np.mean(lengths)), float(np.mean(errors))
    report(
        f"rally mode, seed {RALLY_SETTINGS.seed}: {len(decided)} rallies decided, {voids} voided "
        f"(over max_rally_s); hits per rally mean {mean_len:.1f} (min {min(lengths)}, max {max(lengths)}); "
        f"landing error mean {mean_err:.3f} m, median {np.median(errors):.3f} m over {len(errors)} "
        f"targeted returns, {missed} missed the far half; {dead_hits} strokes at a dead ball; "
        f"{rally_rec.duration_s:.0f} s of play"
    )
    # Rally mode plays the requested rallies whatever the score (a void counts a quarter, as a replay).
    assert len(decided) > 21, "rally mode stopped at the end of an 11-point game"
    assert RALLY_SETTINGS.points <= len(decided) + 0.25 * voids < RALLY_SETTINGS.points + 1
    assert mean_len >= 20
    assert mean_err <= 0.15


# ---- rules, by hand -----------------------------------------------------------------------------------


def first_server_of_game(first_server: int, game: int) -> int:
    """ITTF 2.13.3: who served first in a game receives first in the next."""
    return first_server if game % 2 == 0 else 1 - first_server


def server_at(first: int, a: int, b: int) -> int:
    """Service changes every 2 points, and every point from 10-10."""
    turns = (a + b) if min(a, b) >= 10 else (a + b) // 2
    return first if turns % 2 == 0 else 1 - first


def check_point(server: int, body: list[dict], fault: dict) -> None:
    """The fault that the events of one rally must have produced, judged by hand."""
    reason = F(fault["reason"])  # must be a FaultReason value
    hits = [e for e in body if e["kind"] == "hit"]
    trigger = hits[-1] if hits and hits[-1]["t"] == fault["t"] else None  # a stroke that was itself judged
    strokes = hits[:-1] if trigger is not None else hits
    last = strokes[-1] if strokes else None
    striker = last["player"] if last is not None else server
    receiver = 1 - striker
    start = body.index(last) + 1 if last is not None else 0
    stop = body.index(trigger) if trigger is not None else len(body)
    after = body[start:stop]  # what the ball did since the last stroke
    bounces = [e["side"] for e in after if e["kind"] == "bounce"]
    net = any(e["kind"] == "net" for e in after)
    serve_stroke = len(strokes) == 1
    # A serve must first touch the server's court: what counts for the crossing comes after that.
    crossing = bounces[1:] if serve_stroke and bounces[:1] == [server] else bounces
    who = fault["player"]
    where = f"{reason.value} at t={fault['t']:.3f}: strokes {[h['player'] for h in strokes]}, after: " + str(
        [(e["kind"], e.get("side")) for e in after]
    )
    if reason is F.SERVE_MISSED:
        assert not strokes and who == server, where
    elif reason in (F.SERVE_NOT_OWN_SIDE_FIRST, F.SERVE_DOUBLE_BOUNCE_OWN_SIDE, F.SERVE_NET):
        assert serve_stroke and who == server, where
        if reason is F.SERVE_NOT_OWN_SIDE_FIRST:
            assert bounces[:1] != [server], where
        elif reason is F.SERVE_DOUBLE_BOUNCE_OWN_SIDE:
            assert bounces[:2] == [server, server] and not net, where
        else:
            assert net and receiver not in crossing, where
    elif reason in (F.NET, F.OUT, F.OWN_SIDE_BOUNCE):
        assert who == striker and receiver not in crossing, where
        if reason is F.NET:
            assert net, where
        elif reason is F.OUT:
            assert not net and crossing == [], where
        else:
            assert not serve_stroke and not net and bounces[:1] == [striker], where
    elif reason in (F.DOUBLE_BOUNCE, F.MISSED):
        assert who == receiver and crossing[:1] == [receiver], where
        if reason is F.DOUBLE_BOUNCE:
            assert crossing[:2] == [receiver, receiver], where
        else:
            assert crossing[1:2] in ([], [striker]) and trigger is None, where
    elif reason is F.VOLLEY:
        assert trigger is not None and who == trigger["player"] == receiver, where
        assert receiver not in crossing, where
    elif reason is F.DOUBLE_HIT:
        assert trigger is not None and who == trigger["player"] == striker, where
    else:
        assert reason is F.OUT_OF_TURN and trigger is not None and who == trigger["player"], where
    assert body[-1] is fault, "the fault is the rally's last event before its point"


@pytest.mark.parametrize("which", sorted(RECORDINGS))
def test_events_obey_the_rules(request, which: str) -> None:
    fixture, settings = RECORDINGS[which]
    rec = request.getfixturevalue(fixture)
    events = rec.events
    times = [e["t"] for e in events]
    assert times == sorted(times)
    rallies = split_rallies(events)
    points, games = [0, 0], [0, 0]
    game, game_over = 0, False
    seen = {"deuce serves": 0, "lets": 0, "voids": 0, "games": 0}
    reasons: dict[str, int] = {}
    for serve, body, end in rallies:
        if game_over:
            points, game, game_over = [0, 0], game + 1, False
        first = first_server_of_game(settings.first_server, game)
        server = server_at(first, *points)
        assert serve["player"] == server, f"serve at {serve['t']:.2f}: score {points}, game {game}"
        seen["deuce serves"] += min(points) >= 10
        for e in body:
            if e["kind"] == "bounce":
                x, y = e["pos"][:2]
                assert e["side"] == (0 if x < 0 else 1)
                assert abs(x) <= HALF_LENGTH + R and abs(y) <= HALF_WIDTH + R, (
                    f"bounce off the table at {x, y}"
                )
        hits = [e for e in body if e["kind"] == "hit"]
        judged = end["kind"] == "point" and hits and hits[-1]["t"] == end["t"]
        played = hits[:-1] if judged and body[-1]["reason"] in (F.DOUBLE_HIT, F.OUT_OF_TURN) else hits
        if played:
            assert played[0]["player"] == server, "the server strikes first"
        for a, b in zip(played, played[1:], strict=False):
            assert a["player"] != b["player"], f"player {a['player']} struck twice in a row at {b['t']:.3f}"
        if end["kind"] == "point":
            fault = body[-1] if body else None
            assert fault is not None and fault["kind"] == "fault", f"point at {end['t']} without a fault"
            assert fault["t"] == end["t"] and end["reason"] == fault["reason"]
            assert end["winner"] == 1 - fault["player"]
            check_point(server, body, fault)
            reasons[fault["reason"]] = reasons.get(fault["reason"], 0) + 1
            w = end["winner"]
            points[w] += 1
            assert end["score"] == points, f"point at {end['t']:.2f}"
            if points[w] >= 11 and points[w] - points[1 - w] >= 2:
                games[w] += 1
                game_over = True
                seen["games"] += 1
            assert end["games"] == games
        elif end["kind"] == "let":
            seen["lets"] += 1
            # Lets here come from net serves: the serve touched the net, then the receiver's court or racket.
            assert hits and hits[0]["player"] == server
            assert any(e["kind"] == "net" for e in body[body.index(hits[0]) :])
        else:
            seen["voids"] += 1
            assert isinstance(end["reason"], str) and end["reason"]
    if which == "match":
        # The match stopped because someone won 2 of 3 games, with nothing served after.
        assert max(games) == 2 and rallies[-1][2]["kind"] == "point" and game_over
        assert seen["deuce serves"] > 0, "the test match must reach 10-10 to check serving from deuce"
        assert seen["lets"] > 0
    report(f"{which}: {len(rallies)} rallies, {seen}, faults {reasons}, games {games}")


# ---- sub-frame timing ---------------------------------------------------------------------------------


def quat_axes(q: np.ndarray) -> np.ndarray:
    """Rows: local x, y, z axes of the (w, x, y, z) unit quaternion q in the world."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)],
            [2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)],
            [2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def distance_to_table_top(p: np.ndarray) -> float:
    """Distance from a point to the table top (a 2.74 x 1.525 x 0.025 m slab under z = 0.76 m)."""
    lo = np.array([-HALF_LENGTH, -HALF_WIDTH, TABLE_Z - 0.025])
    hi = np.array([HALF_LENGTH, HALF_WIDTH, TABLE_Z])
    return float(np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0.0)))


def distance_to_blade(rel: np.ndarray) -> float:
    """Distance from a point (blade frame offsets: radial part, normal part) to the blade cylinder."""
    axial, radial = abs(rel[2]), math.hypot(rel[0], rel[1])
    return math.hypot(max(radial - BLADE_RADIUS, 0.0), max(axial - BLADE_HALF, 0.0))


@pytest.mark.parametrize("which", sorted(RECORDINGS))
def test_contacts_happen_at_the_recorded_subframe_time(request, which: str) -> None:
    rec = request.getfixturevalue(RECORDINGS[which][0])
    time, z, vz = rec.time, rec.ball_pos[:, 2], rec.ball_vel[:, 2]
    others = [e["t"] for e in rec.events if e["kind"] in ("hit", "net", "floor")]
    height_err, extrapolated_err, below_after, edge_err = [], [], [], []
    for e in rec.events:
        if e["kind"] != "bounce":
            continue
        t, pos = e["t"], np.asarray(e["pos"])
        if abs(pos[0]) > HALF_LENGTH or abs(pos[1]) > HALF_WIDTH:
            # The ball caught the table's edge: its centre is a radius from the slab, not above the top.
            edge_err.append(abs(distance_to_table_top(pos) - R))
            continue
        k = int(np.searchsorted(time, t, side="right"))  # time[k - 1] <= t < time[k]
        if k == 0 or k >= len(time) or any(time[k - 1] - SUBSTEP < u < time[k] + SUBSTEP for u in others):
            continue
        height_err.append(pos[2] - CONTACT_Z)
        # The vacuum parabola from the frame before reaches the table at t (drag: < 0.5 mm over a frame).
        d = t - time[k - 1]
        extrapolated_err.append(z[k - 1] + vz[k - 1] * d - 0.5 * G * d * d - CONTACT_Z)
        assert z[k - 1] >= CONTACT_Z - 1e-6, f"bounce at {t:.4f}: ball already in the table the frame before"
        # The frame after shows the bounce; one that falls within a substep of t may still show the
        # ball up to a substep of approach inside the table (detected at the next substep, then moved out).
        allowance = 1e-6 if time[k] - t >= SUBSTEP else abs(vz[k - 1]) * SUBSTEP + 2e-4
        below_after.append(CONTACT_Z - z[k])
        assert z[k] >= CONTACT_Z - allowance, (
            f"bounce at {t:.4f}: ball {1e3 * (CONTACT_Z - z[k]):.2f} mm deep"
        )
    height_err, extrapolated_err = np.abs(height_err), np.abs(extrapolated_err)
    plane_err, surface_err, lateral = [], [], []
    for e in rec.events:
        if e["kind"] != "hit":
            continue
        t, p = e["t"], e["player"]
        k = int(np.searchsorted(time, t, side="right"))
        if k == 0 or k >= len(time):
            continue
        f = (t - time[k - 1]) / (time[k] - time[k - 1])
        centre = (1 - f) * rec.paddle_pos[p, k - 1] + f * rec.paddle_pos[p, k]
        q0, q1 = rec.paddle_quat[p, k - 1], rec.paddle_quat[p, k]
        q = (1 - f) * q0 + f * (q1 if q0 @ q1 >= 0 else -q1)
        axes = quat_axes(q / np.linalg.norm(q))
        rel = axes @ (np.asarray(e["pos"]) - centre)  # in the paddle frame: z along the blade normal
        plane_err.append(abs(rel[2]) - (R + BLADE_HALF))
        surface_err.append(distance_to_blade(rel) - R)
        lateral.append(math.hypot(rel[0], rel[1]))
    plane_err, surface_err, lateral = np.array(plane_err), np.array(surface_err), np.array(lateral)
    face = lateral <= BLADE_RADIUS
    report(
        f"{which}: {len(height_err)} bounces on the top: |event z - (table + r)| <= {1e3 * height_err.max():.3f} "
        f"mm, frame-before parabola at t within {1e3 * extrapolated_err.max():.2f} mm, frame after at most "
        f"{1e3 * max(below_after):.2f} mm below; {len(edge_err)} edge bounces within "
        f"{1e3 * max(edge_err, default=0):.2f} mm of a radius from the slab; {len(plane_err)} hits "
        f"({int((~face).sum())} on the rim): blade-plane distance - (r + h) in [{1e3 * plane_err[face].min():.2f}, "
        f"{1e3 * plane_err[face].max():.2f}] mm on the face, distance to the blade - r within "
        f"{1e3 * np.abs(surface_err).max():.2f} mm"
    )
    assert len(height_err) > 50 and len(plane_err) > 50
    assert height_err.max() <= 0.003
    assert extrapolated_err.max() <= 0.003
    assert max(edge_err, default=0.0) <= 0.003
    # Every hit: within r + h + 5 mm of the blade plane, a radius (+-5 mm) from the blade's surface.
    assert plane_err.max() <= 0.005
    assert np.abs(surface_err).max() <= 0.005
    assert np.abs(plane_err[face]).max() <= 0.005


# ---- determinism --------------------------------------------------------------------------------------


def assert_same(a, b) -> None:
    for name in ("time", "ball_pos", "ball_vel", "ball_quat", "ball_spin", "paddle_pos", "paddle_quat"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape and bool(np.all(x == y)), name
    for name in ("paddle_vel", "body_pos", "body_quat"):
        assert bool(np.all(getattr(a, name) == getattr(b, name))), name
    assert all(bool(np.all(x == y)) for x, y in zip(a.qpos, b.qpos, strict=True))
    assert a.events == b.events
    strip = lambda m: {k: v for k, v in m.items() if k != "created_utc"}  # noqa: E731
    assert strip(a.meta) == strip(b.meta)


def test_same_seed_same_recording_other_seed_differs() -> None:
    settings = MatchSettings(mode="match", points=2, seed=11, players=(NOISY, PlayerSpec()))
    a, b = simulate(settings), simulate(settings)
    assert_same(a, b)
    c = simulate(MatchSettings(mode="match", points=2, seed=12, players=(NOISY, PlayerSpec())))
    assert a.events != c.events
    assert a.ball_pos.shape != c.ball_pos.shape or not np.array_equal(a.ball_pos, c.ball_pos)


# ---- humanoids ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "players",
    [
        (PlayerSpec("humanoid", controller="none"), PlayerSpec("humanoid", controller="none")),
        (PlayerSpec("humanoid", handedness="left", height_m=1.6, controller="none"), PlayerSpec()),
        (PlayerSpec("humanoid"), PlayerSpec("humanoid", handedness="left")),
    ],
    ids=["two-standing-humanoids", "standing-left-hander-vs-floating", "two-playing-humanoids"],
)
def test_humanoid_players_are_recorded(tmp_path: Path, players) -> None:
    rec = simulate(MatchSettings(mode="match", points=4, seed=3, players=players))
    rec.validate()
    again = load_recording(save_recording(rec, tmp_path / "h.npz"))
    assert again.events == rec.events
    assert rec.body_pos.shape[2] == 15
    for i, spec in enumerate(players):
        info = rec.meta["players"][i]
        assert info["kind"] == spec.kind
        if spec.kind == "humanoid":
            names = info["body_names"]
            assert len(names) == 15 and rec.qpos[i].shape == (rec.n_frames, 38)
            pelvis = rec.body_pos[i, :, names.index("pelvis")]
            if spec.controller == "none":
                # Held in the ready pose under PD control, nobody falls.
                assert pelvis[:, 2].min() > 0.75, (
                    f"player {i} fell: pelvis down to {pelvis[:, 2].min():.2f} m"
                )
            # The free root (7 of the 38) is the pelvis.
            np.testing.assert_allclose(rec.qpos[i][:, 0:3], pelvis, atol=1e-6)
            # The paddle stays in the playing hand.
            hand = rec.body_pos[i, :, names.index(f"{spec.handedness}_hand")]
            assert np.linalg.norm(rec.paddle_pos[i] - hand, axis=1).max() < 0.25
            # Standing on its own side of the table.
            assert np.all((pelvis[:, 0] < -HALF_LENGTH) if i == 0 else (pelvis[:, 0] > HALF_LENGTH))
        else:
            assert info["body_names"] == [] and rec.qpos[i].shape == (rec.n_frames, 0)
    assert len(rec.events_of("point")) == 4


# ---- divergence ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("inside_block", [False, True], ids=["end-of-block", "inside-a-block"])
def test_a_diverged_ball_voids_the_point_and_the_match_goes_on(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, inside_block: bool
) -> None:
    """NaN ball state once, after the third stroke of the match: at the end of an advance, or from the
    first substep of a multi-frame block on (so that frames inside the block are NaN too)."""
    original = BallWorld.advance
    state = {"hits": 0, "fired_at": None}

    def advance(self, n_substeps: int):
        contacts = original(self, n_substeps)
        state["hits"] += int(np.sum(contacts.surface >= 3))
        if state["fired_at"] is None and state["hits"] >= 3 and len(contacts.env) == 0:
            if inside_block and n_substeps < 20:
                return contacts  # wait for a block of at least 2 frames
            state["fired_at"] = float(self.time[0])
            self.qvel[0, 0:3] = np.nan
            if inside_block:
                self.substep_qpos[0, :, 0:3] = np.nan
                self.substep_qvel[0, :, 0:3] = np.nan
                self.qpos[0, 0:3] = np.nan
        return contacts

    monkeypatch.setattr(BallWorld, "advance", advance)
    rec = simulate(MatchSettings(mode="match", points=3, seed=2))
    assert state["fired_at"] is not None
    rallies = split_rallies(rec.events)
    voids = [(i, s, body, end) for i, (s, body, end) in enumerate(rallies) if end["kind"] == "void"]
    assert len(voids) == 1, [end for _, _, end in rallies]
    i, serve, body, end = voids[0]
    assert "diverg" in end["reason"]
    assert abs(end["t"] - state["fired_at"]) < 0.05
    assert sum(e["kind"] == "hit" for e in body) >= 1, "the void must come mid-rally"
    # The point is replayed by the same server, and the match carries on to the requested points.
    assert rallies[i + 1][0]["player"] == serve["player"]
    assert len(rec.events_of("point")) == 3
    assert np.all(np.isfinite(rec.ball_pos)) and np.all(np.isfinite(rec.ball_vel))
    rec.validate()
    load_recording(save_recording(rec, tmp_path / "void.npz"))


# ---- directed shots -----------------------------------------------------------------------------------


def test_listed_shots_are_played_in_order_to_their_targets() -> None:
    listed = [
        Shot("forehand_drive", (0.9, 0.4), 0),
        Shot("backhand_push", (0.5, -0.3), 0),
        Shot("forehand_smash", (1.0, -0.4), 0),
        Shot("backhand_drive", (0.7, 0.0), 0),
        Shot("forehand_push", (0.6, 0.3), 0),
        Shot("forehand_drive", (1.1, -0.5), 0),
    ]
    # "Whoever's turn": the receiver of the first serve (player 1) plays it; the target is on 0's half.
    anyone = Shot("forehand_push", (-0.6, 0.2), None)
    # The listed player strokes with a third of the default imprecision: at the default 0.03 rad a flat
    # smash goes long about one time in ten. The opponent is sloppier than default, so that some of its
    # balls don't come back and the listed shots have to wait for the next point.
    players = (PlayerSpec(normal_noise_rad=0.01, speed_noise=0.007), PlayerSpec(normal_noise_rad=0.06))
    rec = simulate(MatchSettings(mode="match", points=4, seed=9, shots=(anyone, *listed), players=players))
    events = rec.events
    targeted = [e for e in events if e["kind"] == "hit" and e["target"] is not None]
    assert targeted[0]["player"] == 1
    assert (targeted[0]["skill"], targeted[0]["target"]) == (anyone.skill, list(anyone.target_xy))
    mine = [e for e in targeted if e["player"] == 0]
    assert len(mine) >= len(listed)
    misses = []
    for hit, shot in zip(mine, listed, strict=False):
        assert hit["skill"] == shot.skill and hit["target"] == list(shot.target_xy), (hit, shot)
        k = events.index(hit)
        bounce = next(e for e in events[k + 1 :] if e["kind"] in ("bounce", "hit", "serve", *RALLY_ENDS))
        assert bounce["kind"] == "bounce" and bounce["side"] == 1, f"{shot.skill} did not land: {bounce}"
        misses.append(math.dist(bounce["pos"][:2], shot.target_xy))
    faults_by_1 = sum(e["kind"] == "fault" and e["player"] == 1 for e in events)
    report(
        f"listed shots landed {[round(m, 3) for m in misses]} m from their targets ({faults_by_1} faults by 1)"
    )
    assert max(misses) < 0.3


# ---- serve settings ------------------------------------------------------------------------------


def test_serve_settings_place_the_serve_and_set_the_toss() -> None:
    exact = PlayerSpec(normal_noise_rad=0.0, speed_noise=0.0)
    rec = simulate(
        MatchSettings(
            mode="match",
            points=4,
            seed=2,
            serve_depth_m=0.9,
            serve_y_m=0.3,
            toss_height_m=0.5,
            players=(exact, exact),
            max_rally_s=4.0,
        )  # fmt: skip
    )
    events = rec.events
    serves = [i for i, e in enumerate(events) if e["kind"] == "serve"]
    assert len(serves) >= 4
    for i in serves:
        server = events[i]["player"]
        hit = next(e for e in events[i:] if e["kind"] == "hit")
        assert hit["player"] == server
        # The toss: in vacuum v^2 / 2g = 0.5 m above the hand; drag can only take a little off that.
        during = (rec.time >= events[i]["t"]) & (rec.time <= hit["t"])
        rise = rec.ball_pos[during, 2].max() - rec.ball_pos[during, 2][0]
        assert 0.45 <= rise <= 0.5 + 1e-3, rise
        bounces = [e for e in events[i:] if e["kind"] == "bounce"][:2]
        assert [b["side"] for b in bounces] == [server, 1 - server]
        # 0.9 m from the net on the receiver's court, 0.3 m to the receiver's left.
        want = (0.9, -0.3) if server == 0 else (-0.9, 0.3)
        assert np.hypot(bounces[1]["pos"][0] - want[0], bounces[1]["pos"][1] - want[1]) < 0.12


@pytest.mark.parametrize(
    "field, value",
    [("serve_depth_m", 2.0), ("serve_y_m", -0.9), ("toss_height_m", 0.1), ("toss_height_m", float("nan"))],
)
def test_bad_serve_settings_are_refused_by_name(field, value) -> None:
    with pytest.raises(SettingsError, match=field):
        MatchSettings(**{field: value})


def test_cooperative_humanoids_push_on_the_side_the_ball_comes_to():
    from sim_backend.ballistics.flight import BallState
    from sim_backend.match.loop import Strategies

    # A ball from player 1's end toward player 0 (at -x, facing +x: its right is -y), crossing
    # player 0's end line (x = -1.37) at y = 0.2 - 0.5 * (2.74 / 5) = -0.074: player 0's right.
    to_p0 = BallState(0.0, (1.37, 0.2, 1.0), (-5.0, -0.5, 0.0), (0.0, 0.0, 0.0))
    # ... and a ball toward player 1 (at +x, facing -x: its right is +y), crossing at y = -0.3.
    to_p1 = BallState(0.0, (-1.37, -0.3, 1.0), (6.0, 0.0, 0.5), (0.0, 0.0, 0.0))
    humans = (PlayerSpec(kind="humanoid"), PlayerSpec(kind="humanoid", handedness="left"))
    picker = Strategies(MatchSettings(mode="rally", players=humans), np.random.default_rng(0))
    assert picker.next(0, to_p0).skill == "forehand_push"  # right-hander, ball to its right
    assert picker.next(1, to_p1).skill == "forehand_push"  # left-hander, ball to its left (-y)
    righty = Strategies(MatchSettings(mode="rally", players=(humans[0], humans[0])), np.random.default_rng(0))
    assert righty.next(1, to_p1).skill == "backhand_push"
    # Floating players, competitive matches and listed shots keep their skills.
    floating = Strategies(MatchSettings(mode="rally"), np.random.default_rng(0))
    assert {floating.next(0, to_p0).skill for _ in range(20)} == {
        "forehand_drive",
        "backhand_drive",
        "forehand_push",
    }
    match = Strategies(MatchSettings(mode="match", players=humans), np.random.default_rng(0))
    assert len({match.next(0, to_p0).skill for _ in range(40)}) == 5
    listed = MatchSettings(mode="rally", players=humans, shots=(Shot("forehand_drive", (1.0, 0.0), 0),))
    assert Strategies(listed, np.random.default_rng(0)).next(0, to_p0).skill == "forehand_drive"


# ---- a directed shot's speed and arc ------------------------------------------------------------------


def _first_stroke_flight(shot: Shot) -> tuple[float, float]:
    """Player 0's first listed stroke: its flight time to the next bounce and the ball's bottom over the
    net's top where it crosses x = 0 (read off the recording)."""
    exact = PlayerSpec(normal_noise_rad=0.0, speed_noise=0.0)
    rec = simulate(MatchSettings(mode="rally", points=1, seed=3, shots=(shot,), players=(exact, exact),
                                 first_server=1))  # fmt: skip
    k, hit = next((i, e) for i, e in enumerate(rec.events) if e["kind"] == "hit" and e.get("target"))
    bounce = next(e for e in rec.events[k + 1 :] if e["kind"] == "bounce")
    assert bounce["side"] == 1
    after = (rec.time > hit["t"]) & (rec.time < bounce["t"])
    x, z = rec.ball_pos[after, 0], rec.ball_pos[after, 2]
    j = int(np.flatnonzero(np.diff(np.sign(x)) != 0)[0])
    f = x[j] / (x[j] - x[j + 1])
    bottom = z[j] + f * (z[j + 1] - z[j]) - R
    return bounce["t"] - hit["t"], bottom - (TABLE_Z + 0.1525)  # the net is 15.25 cm high (ITTF)


def test_a_directed_shots_speed_and_arc_shape_its_flight() -> None:
    """The drive's flight-time range is 0.40-0.95 s: its own pace (the fastest flight that clears the net)
    flies under 0.7 s; "slow" plays from 70 % of the range (0.785 s) on; an arc of 0.4 m passes the net
    with the ball's bottom at least 0.4 m over its top (hand arithmetic on the catalogue's range)."""
    own, own_clear = _first_stroke_flight(Shot("forehand_drive", (1.0, 0.2), 0))
    slow, _ = _first_stroke_flight(Shot("forehand_drive", (1.0, 0.2), 0, speed="slow"))
    _, high = _first_stroke_flight(Shot("forehand_drive", (1.0, 0.2), 0, arc_m=0.4))
    report(
        f"drive flight {own:.3f} s (own pace, net +{own_clear:.3f} m), {slow:.3f} s (slow); arc 0.4: +{high:.3f} m"
    )
    assert own < 0.7 and own_clear < 0.4
    assert slow >= 0.40 + 0.7 * 0.55 - 0.03
    assert high >= 0.4 - 0.01
    assert Shot("forehand_drive", (1.0, 0.2), 0, speed="turbo").problem("shot").startswith("shot.speed")
    assert "arc_m" in Shot("forehand_drive", (1.0, 0.2), 0, arc_m=-1.0).problem("shot")


def test_a_shot_numbered_for_a_rally_hit_is_played_at_that_hit() -> None:
    """Player 1 serves (hit 1), player 0 returns (2), player 1 (3), player 0 (4): the listed backhand push for
    hit 4 is player 0's second stroke of the point, its first (hit 2) is its random fallback's."""
    exact = PlayerSpec(normal_noise_rad=0.0, speed_noise=0.0)
    listed = Shot("backhand_push", (0.6, -0.2), 0, hit=4)
    rec = simulate(MatchSettings(mode="rally", points=1, seed=5, shots=(listed,), players=(exact, exact),
                                 first_server=1))  # fmt: skip
    hits = [e for e in rec.events if e["kind"] == "hit"]
    assert len(hits) >= 4 and [h["player"] for h in hits[:4]] == [1, 0, 1, 0]
    assert hits[3]["skill"] == "backhand_push" and hits[3]["target"] == [0.6, -0.2] and hits[3]["shot"] == 0
    assert hits[1]["shot"] is None


def _spin_after_first_stroke(spin: str) -> tuple[float, float, float]:
    """Player 0's listed drive (seed 3, exact players): the ball's topspin (spin along z x the flight's
    horizontal direction: the top of the ball turning forward), its spin about the vertical just after the hit,
    and how far the next bounce (on the far half) is from the target."""
    exact = PlayerSpec(normal_noise_rad=0.0, speed_noise=0.0)
    shot = Shot("forehand_drive", (1.0, 0.2), 0, spin=spin)
    rec = simulate(MatchSettings(mode="rally", points=1, seed=3, shots=(shot,), players=(exact, exact),
                                 first_server=1))  # fmt: skip
    k, hit = next((i, e) for i, e in enumerate(rec.events) if e["kind"] == "hit" and e.get("target"))
    bounce = next(e for e in rec.events[k + 1 :] if e["kind"] in ("bounce", "floor", "net"))
    assert bounce["kind"] == "bounce" and bounce["side"] == 1, bounce
    j = int(np.searchsorted(rec.time, hit["t"])) + 2
    w, v = rec.ball_spin[j], rec.ball_vel[j]
    along = np.array([v[0], v[1], 0.0]) / math.hypot(v[0], v[1])
    return float(w @ np.cross([0.0, 0.0, 1.0], along)), float(w[2]), math.dist(bounce["pos"][:2], (1.0, 0.2))


def test_a_directed_shots_spin_is_brushed_onto_the_ball() -> None:
    """Topspin: the racket brushes up the ball's back, so its top turns forward (positive topspin); backspin the
    opposite; sidespin: brushed toward the flight's left, the ball's back turns left, a negative spin about +z.
    Each still lands on the far half near its target."""
    own, own_z, _ = _spin_after_first_stroke("")
    top, _, top_miss = _spin_after_first_stroke("top")
    back, _, back_miss = _spin_after_first_stroke("back")
    _, side_z, side_miss = _spin_after_first_stroke("side")
    report(f"topspin rad/s: own {own:.0f}, top {top:.0f}, back {back:.0f}; about z: own {own_z:.0f}, side {side_z:.0f}; "
           f"misses {top_miss:.2f} {back_miss:.2f} {side_miss:.2f} m")  # fmt: skip
    assert top > own + 100 and top > 50
    assert back < own - 100
    assert side_z < -100 and abs(side_z) > 3 * abs(own_z)
    assert max(top_miss, back_miss, side_miss) < 0.3
    assert Shot("forehand_drive", (1.0, 0.2), 0, spin="curl").problem("shot").startswith("shot.spin")
