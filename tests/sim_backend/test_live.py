"""Live play: the mouse's pose on its plane, live poses paced to a clock, a live match stopped by the person.

Expected values are hand computations (a ray meeting a plane, a rotation of the z axis), the poses the
test itself gives, and the rules (a point stopped in play is voided).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sim_backend.io.live import (
    LIVE_DEPTH_M,
    LivePoses,
    controller_paddle,
    facing_quat,
    pose_on_plane,
    start_pose,
)
from sim_backend.io.poses import PoseError
from sim_backend.io.recording import load_recording
from sim_backend.match.live import LiveMatch, live_person
from sim_backend.settings import LIVE_POSES, MatchSettings, PlayerSpec, SettingsError
from sim_backend.world.dimensions import TABLE
from sim_backend.world.quat import rotate


def _face(q) -> np.ndarray:
    return np.array(rotate(q, (0.0, 0.0, 1.0)))


def test_the_face_points_at_the_net_tilted_and_turned_as_asked():
    np.testing.assert_allclose(_face(facing_quat(0)), [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(_face(facing_quat(1)), [-1.0, 0.0, 0.0], atol=1e-12)
    tilt, yaw = math.radians(20.0), math.radians(30.0)
    # Side 0 faces +x: tilted up by 20 degrees and turned 30 degrees to the left (+y).
    expected = [math.cos(tilt) * math.cos(yaw), math.cos(tilt) * math.sin(yaw), math.sin(tilt)]
    np.testing.assert_allclose(_face(facing_quat(0, tilt, yaw)), expected, atol=1e-12)
    # Side 1 faces -x; its left is -y.
    expected = [-math.cos(tilt) * math.cos(yaw), -math.cos(tilt) * math.sin(yaw), math.sin(tilt)]
    np.testing.assert_allclose(_face(facing_quat(1, tilt, yaw)), expected, atol=1e-12)
    assert math.isclose(sum(c * c for c in facing_quat(1, tilt, yaw)), 1.0, abs_tol=1e-12)


def test_the_mouse_ray_meets_the_plane_behind_the_end_line():
    x_plane = -(TABLE.half_length_m + 0.5)
    # A camera at (-4, 1, 2) looking along (1, -0.2, -0.3): it meets x = x_plane after s = (x_plane + 4).
    s = x_plane + 4.0
    pose = pose_on_plane((-4.0, 1.0, 2.0), (1.0, -0.2, -0.3), 0, depth_m=0.5)
    assert pose is not None
    np.testing.assert_allclose(pose[0], [x_plane, 1.0 - 0.2 * s, 2.0 - 0.3 * s], atol=1e-12)
    np.testing.assert_allclose(_face(pose[1]), [1.0, 0.0, 0.0], atol=1e-12)
    # Parallel to the plane, or pointing away from it: no pose.
    assert pose_on_plane((-4.0, 1.0, 2.0), (0.0, 1.0, 0.0), 0) is None
    assert pose_on_plane((-4.0, 1.0, 2.0), (-1.0, 0.0, 0.0), 0) is None
    # Side 1's plane is at +x; a ray aimed far below the floor is held above it.
    pose = pose_on_plane((4.0, 0.0, 1.0), (-1.0, 0.0, -2.0), 1, depth_m=LIVE_DEPTH_M)
    assert pose[0][0] == pytest.approx(TABLE.half_length_m + LIVE_DEPTH_M)
    assert pose[0][2] == pytest.approx(0.05)


def test_a_vr_controller_holds_the_paddle_as_a_shakehand_grip():
    """OpenXR's grip space: -Z from the little finger to the thumb (the blade's way), +X into the right palm
    (out of the left): the forehand face on the palm's side, the blade's centre 0.126 m beyond the palm."""
    reach = 0.05 + 0.076  # half the 10 cm handle and the blade's radius
    pos, q = controller_paddle((1.0, 2.0, 1.0), (1.0, 0.0, 0.0, 0.0), "right")
    np.testing.assert_allclose(rotate(q, (1.0, 0.0, 0.0)), [0.0, 0.0, -1.0], atol=1e-12)  # handle to tip
    np.testing.assert_allclose(_face(q), [-1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(pos, [1.0, 2.0, 1.0 - reach], atol=1e-12)
    _, q = controller_paddle((1.0, 2.0, 1.0), (1.0, 0.0, 0.0, 0.0), "left")
    np.testing.assert_allclose(_face(q), [1.0, 0.0, 0.0], atol=1e-12)
    # The controller turned 90 degrees about the vertical: its +X (into the right palm) is world +Y, so the
    # forehand faces -Y; tilted 90 degrees about world x instead, the blade points along +Y.
    c = math.cos(math.pi / 4)
    _, q = controller_paddle((0.0, 0.0, 1.0), (c, 0.0, 0.0, c), "right")
    np.testing.assert_allclose(_face(q), [0.0, -1.0, 0.0], atol=1e-12)
    pos, q = controller_paddle((0.0, 0.0, 1.0), (c, c, 0.0, 0.0), "right")
    np.testing.assert_allclose(rotate(q, (1.0, 0.0, 0.0)), [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(pos, [0.0, reach, 1.0], atol=1e-12)


def test_live_poses_hold_the_simulation_to_the_clock_and_refuse_bad_poses():
    now, slept = [100.0], []

    def sleep(d):
        slept.append(d)
        now[0] += d

    poses = LivePoses(*start_pose(0), clock=lambda: now[0], sleep=sleep)
    assert poses.at(0.0) == start_pose(0)  # the first call starts the clock: no wait
    assert slept == []
    now[0] += 0.01
    poses.at(0.05)  # 0.05 s of simulated time after 0.01 s of wall clock: wait 0.04 s
    assert slept == [pytest.approx(0.04)]
    now[0] += 0.2
    poses.at(0.1)  # behind the clock: no wait, and the lag says by how much
    assert len(slept) == 1
    assert poses.lag_s(0.1) == pytest.approx(0.15)
    poses.put((-1.7, 0.3, 1.0), (2.0, 0.0, 0.0, 0.0))
    assert poses.at(0.1) == ((-1.7, 0.3, 1.0), (1.0, 0.0, 0.0, 0.0))  # normalised
    with pytest.raises(PoseError, match="finite"):
        poses.put((math.nan, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0))
    with pytest.raises(PoseError, match="outside the arena"):
        poses.put((0.0, 0.0, 9.0), (1.0, 0.0, 0.0, 0.0))
    with pytest.raises(PoseError, match="zero"):
        poses.put((0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 0.0))


def test_live_play_needs_one_live_person():
    floating = PlayerSpec(kind="floating")
    with pytest.raises(SettingsError, match="exactly one person"):
        live_person(MatchSettings(players=(floating, floating)))
    live = PlayerSpec(kind="person", poses=LIVE_POSES)
    assert live_person(MatchSettings(players=(floating, live))) == 1


def test_a_live_match_follows_the_person_and_ends_when_stopped(tmp_path):
    """The person holds the paddle wide of the ball (it never touches it), then moves it; the simulated
    paddle is within 1 cm of each pose one write after it was given; `stop` during a point voids it."""
    now = [0.0]
    poses = LivePoses(*start_pose(0), clock=lambda: now[0], sleep=lambda d: now.__setitem__(0, now[0] + d))
    lines: list[str] = []
    held = [(-1.8, 0.75, 1.0), (-1.6, 0.85, 1.2)]  # beyond the table's side: the serves pass it by
    quat = facing_quat(0)
    match = None

    def write(line: str) -> None:
        lines.append(line)
        if not line.startswith("frame"):
            return
        t = json.loads(line[6:])["t"]
        match.take("pose " + " ".join(str(v) for v in (*held[0 if t < 1.5 else 1], *quat)))
        if t >= 3.0:  # mid-point: the floating server's ball is in play from 0.4 s on
            match.take("stop")

    settings = MatchSettings(
        mode="match", points=5, seed=2, players=(PlayerSpec(kind="person", poses=LIVE_POSES), PlayerSpec())
    )
    match = LiveMatch(settings, write, frame_hz=60.0, poses=poses)
    match.take("nonsense")
    match.take("pose 1 2 3")  # too few numbers: counted, not fatal
    assert match.bad_lines == 2
    out = match.run(tmp_path / "live.npz")
    assert lines[-1] == f"done {out}"
    first = json.loads(lines[0][6:])
    assert [p["kind"] for p in first["meta"]["players"]] == ["person", "floating"]
    assert all(len(json.loads(x[6:])["ball"]) == 7 for x in lines if x.startswith("frame"))
    rec = load_recording(out)
    assert rec.events[-1]["kind"] == "void" and rec.events[-1]["reason"].startswith("ended")
    assert not any(e["kind"] == "hit" and e.get("player") == 0 for e in rec.events)
    t, pos = rec.time, rec.paddle_pos[0]
    for k, goal in enumerate(held):
        # Settled on each held pose (from 0.1 s after it is first given to the next).
        window = (t > 0.1) & (t < 1.5) if k == 0 else (t > 1.6) & (t < 2.9)
        err = np.linalg.norm(pos[window] - np.array(goal), axis=1)
        assert window.sum() > 100 and float(np.max(err)) < 0.01, (k, float(np.max(err)))
