"""The person player: pose files refused by line, interpolation by hand, a paddle that follows its poses,
strikes the ball physically (mirror law, no tunnelling) and plays rallies and matches the rules score.

Independent numbers: a quarter of the way from identity to a quarter turn is a 22.5-degree turn; a ball at rest
struck by a face moving at v along its normal leaves at (1 + e) v (the racket mirror law, FACTS.md); the
rules' verdicts come from the hand-written checker of test_match.py.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sim_backend.ballistics.flight import BallState, predict
from sim_backend.ballistics.planner import RacketPlanner, ShotPlan
from sim_backend.cli import main
from sim_backend.io.poses import PoseError, PoseTrack, load_poses, write_poses_csv
from sim_backend.io.recording import load_recording
from sim_backend.match.loop import TOSS_HOLD_S, simulate
from sim_backend.players.floating import FloatingPaddlePlayer, frame_quat
from sim_backend.players.person import PersonRuntime
from sim_backend.settings import DEFAULT_TOSS_HEIGHT_M, MatchSettings, PlayerSpec, SettingsError
from sim_backend.world.ball_world import BallWorld
from tests.sim_backend.test_match import check_point, first_server_of_game, server_at, split_rallies

HEADER = "t,x,y,z,qw,qx,qy,qz"
ROW = "0.0,1.6,0.0,1.0,1,0,0,0"
TABLE_Z = 0.76  # playing surface (ITTF)
HALF_LENGTH = 2.74 / 2
G = 9.81
BLADE_HALF = 0.0052  # blade + rubbers half thickness (dimensions.PaddleDims)
R = 0.020  # ball radius
E_PADDLE = 0.85  # BallPhysics.paddle_restitution's default
RATE_HZ = 240.0


def report(msg: str) -> None:
    print(f"\n[test_person] {msg}")


# ---- the pose file ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "where", "what"),
    [
        ("t,x,y,z,qx,qy,qz,qw\n" + ROW, "line 1", "header"),
        ("", "line 1", "header"),
        (HEADER + "\n", "", "no poses"),
        (HEADER + "\n" + ROW + "\n0.1,1.6,0.0,1.0,1,0,0", "line 3", "expected 8 values"),
        (HEADER + "\n" + ROW + "\n0.1,1.6,zero,1.0,1,0,0,0", "line 3", "y is not a number"),
        (HEADER + "\n0.0,nan,0.0,1.0,1,0,0,0", "line 2", "x must be a finite number"),
        (HEADER + "\n0.0,1.6,0.0,inf,1,0,0,0", "line 2", "z must be a finite number"),
        (HEADER + "\n" + ROW + "\n0.1,1.6,0,1,1,0,0,0\n0.1,1.6,0,1,1,0,0,0", "line 4", "not after"),
        (HEADER + "\n" + ROW + "\n-0.1,1.6,0,1,1,0,0,0", "line 3", "not after"),
        (HEADER + "\n" + ROW + "\n0.1,1.6,0,1,1,0,0.1,0", "line 3", "norm 1.00499"),
        (HEADER + "\n0.0,1.6,0,1,0,0,0,0", "line 2", "norm 0"),
        (HEADER + "\n" + ROW + "\n0.1,7.5,0,1,1,0,0,0", "line 3", "outside the arena"),
        (HEADER + "\n" + ROW + "\n0.1,1.6,0,-0.1,1,0,0,0", "line 3", "outside the arena"),
        (HEADER + "\n" + ROW + "\n0.1,1.6,3.6,1,1,0,0,0", "line 3", "outside the arena"),
    ],
)
def test_bad_csv_pose_files_are_refused_naming_the_line(tmp_path: Path, text: str, where: str, what: str):
    path = tmp_path / "poses.csv"
    path.write_text(text)
    with pytest.raises(PoseError) as e:
        load_poses(path)
    message = str(e.value)
    assert str(path) in message and what in message, message
    if where:
        assert f", {where}:" in message, message


def pose(t: float, **changes) -> dict:
    return {"t": t, "x": 1.6, "y": 0.0, "z": 1.0, "qw": 1.0, "qx": 0.0, "qy": 0.0, "qz": 0.0} | changes


@pytest.mark.parametrize(
    ("data", "where", "what"),
    [
        ({"poses": [pose(0.0), {k: v for k, v in pose(0.1).items() if k != "qz"}]}, "poses[1]", "missing qz"),
        ([pose(0.0), pose(0.1, x="far")], "poses[1]", "x is not a number"),
        ([pose(0.0), pose(0.1, y=True)], "poses[1]", "y must be a finite number"),
        ([pose(0.0), pose(0.1), pose(0.05)], "poses[2]", "not after"),
        ([pose(0.0, qw=0.5)], "poses[0]", "norm 0.5"),
        ([pose(0.0, y=-4.0)], "poses[0]", "outside the arena"),
        ([pose(0.0), 3], "poses[1]", "each pose is an object"),
        ({"samples": []}, "", "a list of poses"),
        ([], "", "no poses"),
    ],
)
def test_bad_json_pose_files_are_refused_naming_the_entry(tmp_path: Path, data, where: str, what: str):
    path = tmp_path / "poses.json"
    path.write_text(json.dumps(data))
    with pytest.raises(PoseError) as e:
        load_poses(path)
    message = str(e.value)
    assert what in message, message
    if where:
        assert f", {where}:" in message, message


def test_unreadable_pose_files_are_refused(tmp_path: Path) -> None:
    with pytest.raises(PoseError, match="does not exist"):
        load_poses(tmp_path / "missing.csv")
    broken = tmp_path / "broken.json"
    broken.write_text("[{")
    with pytest.raises(PoseError, match="not valid JSON"):
        load_poses(broken)


def test_a_person_needs_a_valid_pose_file_in_settings_and_on_the_command_line(tmp_path: Path, capsys):
    with pytest.raises(SettingsError, match=r"^players\[1\]\.poses: a person needs a pose file"):
        MatchSettings(players=(PlayerSpec(), PlayerSpec(kind="person")))
    bad = tmp_path / "bad.csv"
    bad.write_text(HEADER + "\n" + ROW + "\n0.0,1.6,0,1,1,0,0,0\n")
    with pytest.raises(SettingsError, match=r"^players\[0\]\.poses: pose file .*, line 3: time 0 s"):
        MatchSettings(players=(PlayerSpec(kind="person", poses=str(bad)), PlayerSpec()))
    out = tmp_path / "rec.npz"
    for args, message in (
        (["--players", "floating,person"], "--person-poses"),
        (["--players", "floating,floating", "--person-poses", str(bad)], "no player is a person"),
        (["--players", "floating,person", "--person-poses", f"{bad},{bad}"], "1 persons play, got 2"),
        (["--players", "floating,person", "--person-poses", str(bad)], "line 3"),
    ):
        assert main(["simulate", *args, "--out", str(out), "--quiet"]) == 2
        assert message in capsys.readouterr().err
        assert not out.exists()


def test_poses_interpolate_linearly_and_by_slerp_and_hold_outside() -> None:
    half = math.sqrt(0.5)
    quarter_z = (half, 0.0, 0.0, half)  # 90 degrees about z
    track = PoseTrack((1.0, 2.0), ((1.0, 0.0, 1.0), (2.0, -1.0, 1.5)), ((1.0, 0.0, 0.0, 0.0), quarter_z))
    pos, q = track.at(1.25)
    assert pos == pytest.approx((1.25, -0.25, 1.125))
    half_angle = math.radians(22.5) / 2  # a quarter of the way: 22.5 degrees about z
    assert q == pytest.approx((math.cos(half_angle), 0.0, 0.0, math.sin(half_angle)))
    assert track.at(0.0) == ((1.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0))
    assert track.at(5.0) == ((2.0, -1.0, 1.5), quarter_z)


def test_far_hemisphere_samples_slerp_the_short_way(tmp_path: Path) -> None:
    half = math.sqrt(0.5)
    path = tmp_path / "poses.csv"
    path.write_text(f"{HEADER}\n0,1.6,0,1,1,0,0,0\n1,1.6,0,1,{-half},0,0,{-half}\n")
    _, q = load_poses(path).at(0.5)
    assert abs(q[0]) == pytest.approx(math.cos(math.radians(22.5)))
    assert abs(q[3]) == pytest.approx(math.sin(math.radians(22.5)))


# ---- following the poses ------------------------------------------------------------------------------


def smooth_track(path: Path, rate_hz: float = 100.0, duration_s: float = 8.0) -> Path:
    """A smooth choreography in front of player 1's end: a figure of eight (0.9 m wide, 0.4 m high,
    up to 3.9 m/s) while the face, looking at the table, turns +-30 degrees about the vertical."""
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    pos = np.stack(
        [
            1.75 + 0.15 * np.sin(2 * math.pi * 0.6 * t),
            0.45 * np.sin(2 * math.pi * 1.25 * t),
            1.0 + 0.2 * np.sin(2 * math.pi * 2.5 * t),
        ],
        axis=1,
    )
    face = math.radians(30.0) * np.sin(2 * math.pi * 1.25 * t)
    # Face along -x (toward the table) turned by `face` about z: q = rot_z(face) * rot_y(-90 deg).
    c, s = math.cos(-math.pi / 4), math.sin(-math.pi / 4)
    quats = [
        (math.cos(a / 2) * c, -math.sin(a / 2) * s, math.cos(a / 2) * s, math.sin(a / 2) * c) for a in face
    ]
    return write_poses_csv(path, t, pos, quats)


def follow_errors(rec, track: PoseTrack, player: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Distance (m) and angle (deg) of the simulated paddle from the file's pose at each frame, frames within
    20 ms of the person's contacts left out."""
    hits = [e["t"] for e in rec.events if e["kind"] == "hit" and e["player"] == player]
    dist, angle = [], []
    for i, t in enumerate(rec.time):
        if any(abs(t - h) < 0.02 for h in hits):
            continue
        p, q = track.at(float(t))
        dist.append(np.linalg.norm(rec.paddle_pos[player, i] - p))
        d = min(1.0, abs(float(np.dot(rec.paddle_quat[player, i], q))))
        angle.append(2.0 * math.degrees(math.acos(d)))
    return np.asarray(dist), np.asarray(angle)


@pytest.mark.parametrize("agent", ["floating", "humanoid"])
def test_the_paddle_follows_a_smooth_pose_file_at_240_hz(tmp_path: Path, agent: str) -> None:
    path = smooth_track(tmp_path / "smooth.csv")
    track = load_poses(path)
    spec = PlayerSpec(kind=agent, controller="none")
    settings = MatchSettings(
        points=2, seed=0, rate_hz=RATE_HZ, players=(spec, PlayerSpec(kind="person", poses=str(path)))
    )
    rec = simulate(settings)
    assert rec.meta["players"][1]["kind"] == "person"
    dist, angle = follow_errors(rec, track)
    assert len(dist) > 0.9 * len(rec.time)
    report(
        f"vs {agent}: follow error over {len(dist)} frames at 240 Hz: median {1000 * np.median(dist):.2g} mm, "
        f"p95 {1000 * np.percentile(dist, 95):.2g} mm, max {1000 * dist.max():.2g} mm; angle p95 "
        f"{np.percentile(angle, 95):.2g} deg"
    )
    assert np.median(dist) <= 0.01
    assert np.percentile(dist, 95) <= 0.01
    assert np.percentile(angle, 95) <= 1.0


def test_a_fast_swing_meets_a_ball_at_rest_and_sends_it_off_at_one_plus_e_times_its_speed() -> None:
    """A 15 m/s swing written at 120 Hz moves the blade 12.5 cm between writes, more than ball and blade
    together (5 cm): a paddle placed at each pose would jump past the ball; one moved by its velocity
    meets it where the kinematics say and returns it by the mirror law."""
    speed, rate = 15.0, 120.0
    ball_x = 1.5
    x0 = ball_x + 0.6  # the face (its -x side looks at the table) reaches the ball at t = (0.6 - h - r) / v
    face = frame_quat((-1.0, 0.0, 0.0), True, (-1.0, 0.0, 0.0))
    track = PoseTrack((0.0, 0.2), ((x0, 0.0, 1.0), (x0 - speed * 0.2, 0.0, 1.0)), (face, face))
    world = BallWorld(1, n_paddles=2)
    world.park_paddle(0, [0])
    person = PersonRuntime(1, PlayerSpec(), RacketPlanner(), track)
    substeps = round(1.0 / rate / world.dt_s)
    person.attach(world, substeps * world.dt_s)
    world.set_ball([0], (ball_x, 0.0, 1.0), (0.0, 0.0, 0.0))
    t, hits = 0.0, []
    while t < 0.1:
        c = person.paddle(t)
        world.set_paddle_one(1, 0, c.pos, c.quat, c.vel, c.angvel)
        contacts = world.advance(substeps)
        hits += [(float(contacts.t_s[i]), contacts.vel_out[i]) for i in range(len(contacts.env))]
        t = float(world.time[0])
    t_touch = (0.6 - BLADE_HALF - R) / speed
    assert len(hits) == 1, hits
    t_hit, vel_out = hits[0]
    report(
        f"fast swing: contact at {t_hit * 1000:.2f} ms (kinematics {t_touch * 1000:.2f}), ball out {vel_out}"
    )
    # Dated within 1.5 ball substeps: the ball world dates a speculative contact by its gap over the closing
    # speed, measured here about one substep early at 15 m/s (13 mm of swing; docs/person.md).
    assert t_hit == pytest.approx(t_touch, abs=1.5 * world.dt_s)
    # The ball fell g * t before the contact: tiny beside the swing.
    assert vel_out[0] == pytest.approx(-(1 + E_PADDLE) * speed, rel=0.01)
    assert world.ball_pos[0, 0] < person.paddle(t).pos[0] - BLADE_HALF - R  # in front of the face, not behind


# ---- playing against the agent ------------------------------------------------------------------------


def swing_file(path: Path, plan: ShotPlan, t_from: float, player: int = 1) -> Path:
    """A person's choreography for one stroke: the floating player's swing for `plan` (waiting at its ready
    pose until `t_from`, then a Hermite move into a straight swing through the planned contact with the
    planned face and racket velocity, and back to ready), sampled at 240 Hz."""
    swing = FloatingPaddlePlayer(player, RacketPlanner())
    swing.follow(plan, t_from, forehand=True)
    times = np.arange(0.0, plan.t_hit_s + 0.6, 1.0 / RATE_HZ)
    commands = [swing.command(float(t)) for t in times]
    return write_poses_csv(path, times, [c.pos for c in commands], [c.quat for c in commands])


def still_file(path: Path, player: int = 1) -> Path:
    """A person who holds their paddle at the floating player's ready pose."""
    ready = FloatingPaddlePlayer(player, RacketPlanner())
    return write_poses_csv(path, [0.0], [ready.ready_pos], [ready.ready_quat])


def rally_settings(path: Path, **changes) -> MatchSettings:
    agent = PlayerSpec(normal_noise_rad=0.0, speed_noise=0.0)
    fields = dict(mode="rally", points=1, seed=3, rate_hz=RATE_HZ, serve_depth_m=0.9, serve_y_m=0.2)
    return MatchSettings(**(fields | changes), players=(agent, PlayerSpec(kind="person", poses=str(path))))


def check_rules(rec, settings: MatchSettings) -> list[dict]:
    """Every rally's server and verdict as test_match's hand-written rules say; the point events."""
    points, game = [0, 0], 0
    ends = []
    for serve, body, end in split_rallies(rec.events):
        server = server_at(first_server_of_game(settings.first_server, game), *points)
        assert serve["player"] == server
        assert end["kind"] == "point", end
        check_point(server, body, body[-1])
        points[end["winner"]] += 1
        assert end["score"] == points
        ends.append(end)
    return ends


def assert_mirror_law(hit: dict, rec, player: int = 1) -> None:
    """The ball left the face as the mirror law says for the simulated paddle's own velocity and normal."""
    i = int(np.searchsorted(rec.time, hit["t"])) - 1  # the frame whose step holds the contact
    v_r = rec.paddle_vel[player, i]
    q = rec.paddle_quat[player, i]
    w, x, y, z = q
    normal = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])  # local +z
    v_in, v_out = np.array(hit["vel_in"]), np.array(hit["vel_out"])
    expected = np.dot(v_r, normal) + E_PADDLE * (np.dot(v_r, normal) - np.dot(v_in, normal))
    assert np.dot(v_out, normal) == pytest.approx(expected, rel=0.02, abs=0.05)
    assert np.linalg.norm(v_out - v_in) > 3.0


def test_a_scripted_swing_returns_the_serve_physically_and_the_rally_is_scored(tmp_path: Path) -> None:
    """First the person holds still and the agent's serve is seen; then the person's file is the planner's
    stroke at that serve (from its bounce on the agent's side), and the same seed replays the same serve."""
    target = (-0.9, -0.3)
    still = simulate(rally_settings(still_file(tmp_path / "still.csv")))
    bounce = next(e for e in still.events if e["kind"] == "bounce" and e["side"] == 0)
    i = int(np.searchsorted(still.time, bounce["t"])) + 1
    ball = BallState(float(still.time[i]), tuple(still.ball_pos[i]), tuple(still.ball_vel[i]),
                     tuple(still.ball_spin[i]))  # fmt: skip
    planner = RacketPlanner()
    plan = planner.plan_return(planner.hit_point(ball, 1), target)
    path = swing_file(tmp_path / "swing.csv", plan, ball.t_s)
    settings = rally_settings(path)
    rec = simulate(settings)
    hits = [e for e in rec.events if e["kind"] == "hit"]
    person = [e for e in hits if e["player"] == 1]
    assert len(person) == 1
    assert person[0]["t"] == pytest.approx(plan.t_hit_s, abs=0.005)
    assert_mirror_law(person[0], rec)
    landing = next(e for e in rec.events if e["kind"] == "bounce" and e["t"] > person[0]["t"])
    report(f"scripted return: landed {math.dist(landing['pos'][:2], target) * 100:.1f} cm from its target")
    assert landing["side"] == 0 and math.dist(landing["pos"][:2], target) < 0.1
    assert hits[-1]["player"] == 0 and len(hits) == 3  # the agent returned it; the file had no more strokes
    (end,) = check_rules(rec, settings)
    assert end["winner"] == 0 and end["reason"] == "missed"


def test_a_scripted_serve_from_the_persons_toss_spot_is_legal(tmp_path: Path) -> None:
    """The person's toss: from the fixed spot 0.4 s into the point; their file swings the planner's serve."""
    toss = (HALF_LENGTH + 0.12, 0.0, TABLE_Z + 0.14)
    up = math.sqrt(2 * G * DEFAULT_TOSS_HEIGHT_M)
    planner = RacketPlanner()
    flight = predict(
        BallState(TOSS_HOLD_S, toss, (0.0, 0.0, up), (0.0, 0.0, 0.0)),
        planner.physics,
        duration_s=1.0,
        max_bounces=0,
    )
    strike = next(s for s in flight.states if s.vel[2] < 0 and s.pos[2] <= toss[2] + 0.16)
    target = (-0.8, 0.2)
    plan = planner.plan_serve(strike, 1, target)
    path = swing_file(tmp_path / "serve.csv", plan, strike.t_s - 0.25)
    settings = rally_settings(path, mode="match", first_server=1, seed=5, serve_depth_m=None, serve_y_m=None)
    rec = simulate(settings)
    serve = next(e for e in rec.events if e["kind"] == "serve")
    i = int(np.searchsorted(rec.time, serve["t"]))
    assert rec.ball_pos[i] == pytest.approx(toss, abs=1e-3)
    hit = next(e for e in rec.events if e["kind"] == "hit")
    assert hit["player"] == 1
    assert_mirror_law(hit, rec)
    bounces = [e for e in rec.events if e["kind"] == "bounce" and e["t"] > hit["t"]][:2]
    assert [b["side"] for b in bounces] == [1, 0]  # the server's court, then the receiver's
    assert math.dist(bounces[1]["pos"][:2], target) < 0.1
    (end,) = check_rules(rec, settings)
    assert end["winner"] == 0 and end["reason"] == "missed"  # the agent returned it, the file had no more


def test_a_game_against_a_still_person_is_scored_by_the_rules(tmp_path: Path) -> None:
    """Competitive: the agent serves two points in four and wins each when the person does not return it;
    the person's two serves are tossed and never struck (serve missed). 11-0, and the match is over."""
    path = still_file(tmp_path / "still.csv")
    settings = MatchSettings(
        mode="match", points=20, seed=2, players=(PlayerSpec(), PlayerSpec(kind="person", poses=str(path)))
    )
    rec = simulate(settings)
    ends = check_rules(rec, settings)
    assert [e["winner"] for e in ends] == [0] * 11 and ends[-1]["score"] == [11, 0]
    assert ends[-1]["games"] == [1, 0]
    servers = [e["player"] for e in rec.events if e["kind"] == "serve"]
    assert servers == [server_at(0, n, 0) for n in range(11)]
    for server, end in zip(servers, ends, strict=True):
        assert end["reason"] == ("serve_missed" if server == 1 else "missed"), (server, end)


def test_the_command_line_plays_a_person_from_a_json_file(tmp_path: Path, capsys) -> None:
    csv_path = smooth_track(tmp_path / "smooth.csv", duration_s=3.0)
    track = load_poses(csv_path)
    json_path = tmp_path / "smooth.json"
    fields = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")
    rows = [
        dict(zip(fields, (t, *p, *q), strict=True))
        for t, p, q in zip(track.t_s, track.pos, track.quat, strict=True)
    ]
    json_path.write_text(json.dumps({"poses": rows}))
    from_json = load_poses(json_path)
    assert from_json.t_s == track.t_s and from_json.pos == track.pos
    assert np.allclose(from_json.quat, track.quat, atol=1e-15)
    out = tmp_path / "rec.npz"
    args = ["simulate", "--players", "floating,person", "--person-poses", str(json_path), "--points", "1"]
    assert main([*args, "--out", str(out), "--quiet"]) == 0
    rec = load_recording(out)
    assert [p["kind"] for p in rec.meta["players"]] == ["floating", "person"]
    dist, _ = follow_errors(rec, track)
    assert np.median(dist) <= 0.01
