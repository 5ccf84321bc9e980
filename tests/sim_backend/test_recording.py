"""Recording archive: round trip, atomic writes and every validation error."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sim_backend.io.recording import (
    FORMAT_VERSION,
    PlayerInfo,
    Recording,
    RecordingError,
    load_recording,
    make_meta,
    save_recording,
)
from sim_backend.world.dimensions import BALL, GRAVITY_MPS2, TABLE

RATE_HZ = 120.0
T0_S = 0.25
BALL_P0 = np.array([-1.2, 0.1, 1.0])
BALL_V0 = np.array([4.0, -0.2, 1.5])
BALL_SPIN = np.array([0.0, 150.0, 0.0])  # topspin for a ball flying toward +x
BODY_NAMES = ("torso", "r_hand")
# Per body: circle centre, radius (m) and angular speed (rad/s), in the horizontal plane.
BODY_CIRCLES = ((np.array([-1.8, 0.0, 1.2]), 0.1, 2.0), (np.array([-1.6, 0.3, 1.0]), 0.3, 5.0))


def axis_angle_quat(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(w, x, y, z) quaternions of rotations by `angle` (T,) about the unit `axis`."""
    half = np.asarray(angle)[:, None] / 2
    return np.concatenate([np.cos(half), np.sin(half) * axis], axis=1)


def ball_pos_at(t: np.ndarray) -> np.ndarray:
    """The analytic parabola the synthetic ball follows."""
    s = (np.asarray(t) - T0_S)[..., None]
    return BALL_P0 + BALL_V0 * s + 0.5 * np.array([0.0, 0.0, -GRAVITY_MPS2]) * s**2


def ball_quat_at(t: np.ndarray) -> np.ndarray:
    omega = np.linalg.norm(BALL_SPIN)
    return axis_angle_quat(BALL_SPIN / omega, omega * (np.asarray(t) - T0_S))


def body_pose_at(b: int, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body b moves on its circle, yawing with it."""
    centre, radius, w = BODY_CIRCLES[b]
    phase = w * t
    pos = centre + radius * np.stack([np.cos(phase), np.sin(phase), np.zeros_like(t)], axis=1)
    return pos, axis_angle_quat(np.array([0.0, 0.0, 1.0]), phase)


def make_recording(
    n_frames: int = 240, events: list[dict[str, Any]] | None = None, floating_only: bool = False
) -> Recording:
    """Player 0 humanoid (2 bodies, nq 3) unless floating_only; player 1 floating (padded bodies, nq 0)."""
    t = T0_S + np.arange(n_frames) / RATE_HZ
    humanoid = PlayerInfo("humanoid", "right", 1.75, BODY_NAMES, ("root", "shoulder"))
    floating = PlayerInfo("floating", "left", 1.7)
    players = [floating, floating] if floating_only else [humanoid, floating]
    n_bodies = 0 if floating_only else len(BODY_NAMES)

    ball_pos = ball_pos_at(t)
    ball_vel = BALL_V0 + np.array([0.0, 0.0, -GRAVITY_MPS2]) * (t - T0_S)[:, None]
    paddle_pos = np.stack([ball_pos + [-0.3, 0.0, 0.0], ball_pos + [0.3, 0.1, 0.0]])
    paddle_quat = np.stack(
        [axis_angle_quat(np.array([1.0, 0.0, 0.0]), 0.5 * t), axis_angle_quat(np.array([0.0, 0.6, 0.8]), -t)]
    )
    body_pos = np.zeros((2, n_frames, n_bodies, 3))
    body_quat = np.zeros((2, n_frames, n_bodies, 4))
    body_quat[..., 0] = 1.0
    for b in range(n_bodies):
        body_pos[0, :, b], body_quat[0, :, b] = body_pose_at(b, t)
    qpos0 = np.zeros((n_frames, 0)) if floating_only else np.stack([np.sin(t), np.cos(t), t], axis=1)
    return Recording(
        time=t,
        ball_pos=ball_pos,
        ball_vel=ball_vel,
        ball_quat=ball_quat_at(t),
        ball_spin=np.tile(BALL_SPIN, (n_frames, 1)),
        paddle_pos=paddle_pos,
        paddle_quat=paddle_quat,
        paddle_vel=np.gradient(paddle_pos, t, axis=1),
        body_pos=body_pos,
        body_quat=body_quat,
        qpos=[qpos0, np.zeros((n_frames, 0))],
        events=events if events is not None else default_events(),
        meta=make_meta(RATE_HZ, players, seed=1234, settings={"skill_noise": 0.1}),
    )


def default_events() -> list[dict[str, Any]]:
    return [
        {"t": 0.3, "kind": "serve", "player": 0},
        {
            "t": 0.3125,
            "kind": "hit",
            "player": 0,
            "pos": [-1.2, 0.1, 1.0],
            "vel_in": [0.0, 0.0, -1.0],
            "vel_out": [4.0, -0.2, 1.5],
            "target": [1.0, 0.3],
            "skill": "serve_topspin",
        },
        {"t": 0.55, "kind": "bounce", "side": 0, "pos": [-0.5, 0.05, 0.78]},
        {"t": 0.9, "kind": "bounce", "side": 1, "pos": [0.9, 0.2, 0.78]},
        {"t": 1.2, "kind": "floor", "pos": [2.0, 0.3, 0.02]},
        {"t": 1.2, "kind": "fault", "player": 1, "reason": "no_return"},
        {"t": 1.2, "kind": "point", "winner": 0, "score": [1, 0], "games": [0, 0], "reason": "no_return"},
    ]


def assert_recordings_equal(a: Recording, b: Recording) -> None:
    for f in dataclasses.fields(Recording):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "qpos":
            assert len(x) == len(y)
            for qa, qb in zip(x, y, strict=True):
                np.testing.assert_array_equal(qa, qb)
                assert qa.shape == qb.shape
        elif isinstance(x, np.ndarray):
            assert y.dtype == np.float64, f.name
            assert x.shape == y.shape, f.name
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            assert json.loads(json.dumps(x)) == y, f.name


@pytest.mark.parametrize("name", ["match.npz", "match.rec", "match"])
def test_round_trip(tmp_path: Path, name: str) -> None:
    rec = make_recording()
    path = save_recording(rec, tmp_path / name)
    # Written exactly where asked: np.savez must not have appended ".npz".
    assert path == tmp_path / name
    assert os.listdir(tmp_path) == [name]
    assert_recordings_equal(rec, load_recording(path))


def test_round_trip_floating_players_keep_zero_bodies(tmp_path: Path) -> None:
    rec = make_recording(floating_only=True)
    loaded = load_recording(save_recording(rec, tmp_path / "f.npz"))
    assert loaded.body_pos.shape == (2, 240, 0, 3)
    assert loaded.body_quat.shape == (2, 240, 0, 4)
    assert [q.shape for q in loaded.qpos] == [(240, 0), (240, 0)]
    assert_recordings_equal(rec, loaded)


def test_numpy_values_in_events_are_stored_as_json(tmp_path: Path) -> None:
    events = default_events()
    events[1] = {**events[1], "player": np.int64(0), "pos": np.array([-1.2, 0.1, 1.0])}
    loaded = load_recording(save_recording(make_recording(events=events), tmp_path / "r.npz"))
    assert loaded.events[1]["player"] == 0
    assert loaded.events[1]["pos"] == [-1.2, 0.1, 1.0]


def test_helpers() -> None:
    rec = make_recording()
    assert rec.n_frames == 240
    assert rec.n_players == 2
    assert rec.rate_hz == RATE_HZ
    assert rec.duration_s == pytest.approx(239 / RATE_HZ)
    assert [e["t"] for e in rec.events_of("bounce")] == [0.55, 0.9]
    assert rec.events_of("let") == []
    with pytest.raises(ValueError, match="unknown event kind"):
        rec.events_of("bounces")


def test_make_meta() -> None:
    meta = make_recording().meta
    assert meta["format_version"] == FORMAT_VERSION
    assert meta["arena"]["table"] == dataclasses.asdict(TABLE)
    assert meta["arena"]["ball"]["radius_m"] == BALL.radius_m
    assert set(meta["versions"]) == {"sim_backend", "mujoco", "numpy"}
    assert meta["players"][0]["body_names"] == list(BODY_NAMES)
    assert meta["players"][1] == {
        "kind": "floating",
        "handedness": "left",
        "height_m": 1.7,
        "body_names": [],
        "joint_names": [],
    }
    assert meta["created_utc"].endswith("+00:00")


def test_save_is_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "match.npz"
    original = make_recording()
    save_recording(original, path)

    def savez_then_crash(file: Any, **arrays: np.ndarray) -> None:
        file.write(b"PK\x03\x04 half an archive")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", savez_then_crash)
    with pytest.raises(OSError, match="disk full"):
        save_recording(make_recording(n_frames=300), path)
    assert os.listdir(tmp_path) == ["match.npz"]
    assert_recordings_equal(original, load_recording(path))


def test_save_refuses_an_invalid_recording(tmp_path: Path) -> None:
    rec = make_recording()
    rec.ball_pos[3, 1] = np.inf
    with pytest.raises(RecordingError, match="ball_pos"):
        save_recording(rec, tmp_path / "bad.npz")
    assert os.listdir(tmp_path) == []


def rewrite(src: Path, dst: Path, drop: tuple[str, ...] = (), **replace: Any) -> Path:
    """Copy the archive at `src` to `dst` bypassing validation, dropping and replacing members."""
    with np.load(src) as npz:
        arrays = {k: npz[k] for k in npz.files if k not in drop}
    arrays |= replace
    with open(dst, "wb") as f:
        np.savez(f, **arrays)
    return dst


def edited_meta(src: Path, **changes: Any) -> np.ndarray:
    with np.load(src) as npz:
        meta = json.loads(str(npz["meta"][()]))
    meta |= changes
    return np.array(json.dumps(meta))


def test_load_rejects_a_newer_version(tmp_path: Path) -> None:
    good = save_recording(make_recording(), tmp_path / "good.npz")
    # A newer file may have other keys; the version error must come first and name both versions.
    bad = rewrite(good, tmp_path / "v2.npz", drop=("ball_vel",), meta=edited_meta(good, format_version=2))
    with pytest.raises(RecordingError, match=r"format_version.* 2, newer than the supported version 1"):
        load_recording(bad)


@pytest.mark.parametrize("version", [0, "1", None, 1.5])
def test_load_rejects_an_unknown_version(tmp_path: Path, version: Any) -> None:
    good = save_recording(make_recording(), tmp_path / "good.npz")
    bad = rewrite(good, tmp_path / "bad.npz", meta=edited_meta(good, format_version=version))
    with pytest.raises(RecordingError, match=r"format_version: unknown format version .* reads version 1"):
        load_recording(bad)


def _nan_ball_pos(rec: Recording) -> dict[str, Any]:
    ball_pos = rec.ball_pos.copy()
    ball_pos[17, 2] = np.nan
    return {"ball_pos": ball_pos}


def _repeated_time(rec: Recording) -> dict[str, Any]:
    time = rec.time.copy()
    time[10] = time[9]
    return {"time": time}


def _dropped_frame(rec: Recording) -> dict[str, Any]:
    return {"time": np.concatenate([rec.time[:50], rec.time[50:] + 1 / RATE_HZ])}


def _event_json(events: Any) -> dict[str, Any]:
    return {"events": np.array(json.dumps(events))}


CORRUPTIONS: dict[str, tuple[tuple[str, ...], Any, str]] = {
    # name: (members dropped, function of the recording giving replaced members, expected message)
    "missing ball_vel": (("ball_vel",), None, r"ball_vel: missing"),
    "missing qpos_1": (("qpos_1",), None, r"qpos_1: missing"),
    "missing events": (("events",), None, r"events: missing"),
    "missing meta": (("meta",), None, r"meta: missing"),
    "short ball_vel": ((), lambda r: {"ball_vel": r.ball_vel[:-1]}, r"ball_vel: shape \(239, 3\)"),
    "ball_quat 3 wide": ((), lambda r: {"ball_quat": r.ball_quat[:, :3]}, r"ball_quat: shape"),
    "paddle_pos 1 player": ((), lambda r: {"paddle_pos": r.paddle_pos[:1]}, r"paddle_pos: shape"),
    "body_quat short": ((), lambda r: {"body_quat": r.body_quat[:, :-1]}, r"body_quat: shape"),
    "body_pos wrong B": ((), lambda r: {"body_pos": r.body_pos[:, :, :1]}, r"body_pos: shape"),
    "qpos_0 short": ((), lambda r: {"qpos_0": r.qpos[0][1:]}, r"qpos_0: shape"),
    "NaN in ball_pos": ((), _nan_ball_pos, r"ball_pos: non-finite value nan at index \(17, 2\)"),
    "inf in qpos_0": ((), lambda r: {"qpos_0": r.qpos[0] * np.inf}, r"qpos_0: non-finite"),
    "repeated time": ((), _repeated_time, r"time: not strictly increasing at index 10"),
    "dropped frame": ((), _dropped_frame, r"time: step .* at index 50 is not 1 / meta.rate_hz"),
    "unnormalised quat": ((), lambda r: {"paddle_quat": r.paddle_quat * 1.1}, r"paddle_quat: quaternion"),
    "object array": ((), lambda r: {"ball_spin": np.array([None] * 3, dtype=object)}, r"ball_spin"),
    "events not JSON": ((), lambda r: {"events": np.array("[{")}, r"events: invalid JSON"),
    "events not a string": ((), lambda r: {"events": np.zeros(3)}, r"events: expected a 0-d unicode"),
    "unknown event kind": ((), lambda r: _event_json([{"t": 0.3, "kind": "smash"}]), r"events\[0\].kind"),
    "event outside time span": (
        (),
        lambda r: _event_json([{"t": 9.0, "kind": "let"}]),
        r"events\[0\] \(let\).t",
    ),
    "event missing field": (
        (),
        lambda r: _event_json([{"t": 0.3, "kind": "bounce", "pos": [0, 0, 0.78]}]),
        r"events\[0\] \(bounce\): missing 'side'",
    ),
}


@pytest.mark.parametrize("case", CORRUPTIONS)
def test_load_names_the_broken_field(tmp_path: Path, case: str) -> None:
    drop, replace, message = CORRUPTIONS[case]
    rec = make_recording()
    good = save_recording(rec, tmp_path / "good.npz")
    bad = rewrite(good, tmp_path / "bad.npz", drop=drop, **(replace(rec) if replace else {}))
    with pytest.raises(RecordingError, match=message):
        load_recording(bad)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"rate_hz": 60.0}, r"meta.rate_hz: 60.0, expected a number >= 120"),
        ({"arena": {"table": {}, "net": {}, "ball": {}}}, r"meta.arena: missing 'paddle'"),
        ({"players": "two"}, r"meta.players: expected a list"),
        ({"seed": "abc"}, r"meta.seed"),
        ({"versions": {"numpy": "2"}}, r"meta.versions: missing 'sim_backend', 'mujoco'"),
    ],
)
def test_load_names_the_broken_meta_field(tmp_path: Path, changes: dict[str, Any], message: str) -> None:
    good = save_recording(make_recording(), tmp_path / "good.npz")
    bad = rewrite(good, tmp_path / "bad.npz", meta=edited_meta(good, **changes))
    with pytest.raises(RecordingError, match=message):
        load_recording(bad)


def test_load_rejects_missing_meta_key(tmp_path: Path) -> None:
    good = save_recording(make_recording(), tmp_path / "good.npz")
    with np.load(good) as npz:
        meta = json.loads(str(npz["meta"][()]))
    del meta["created_utc"]
    bad = rewrite(good, tmp_path / "bad.npz", meta=np.array(json.dumps(meta)))
    with pytest.raises(RecordingError, match=r"meta: missing 'created_utc'"):
        load_recording(bad)


def test_load_rejects_a_missing_file(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="no such file"):
        load_recording(tmp_path / "nope.npz")


def test_load_rejects_a_non_zip_file(tmp_path: Path) -> None:
    path = tmp_path / "notes.npz"
    path.write_text("not a recording\n")
    with pytest.raises(RecordingError, match=r"not an \.npz \(zip\) archive"):
        load_recording(path)


def test_load_rejects_a_truncated_file(tmp_path: Path) -> None:
    path = save_recording(make_recording(), tmp_path / "r.npz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordingError, match=r"not an \.npz \(zip\) archive, or truncated"):
        load_recording(path)


def test_load_names_a_corrupt_member(tmp_path: Path) -> None:
    rec = make_recording()
    path = save_recording(rec, tmp_path / "r.npz")
    data = bytearray(path.read_bytes())
    # np.savez stores members uncompressed, so the array's bytes appear verbatim; the CRC check catches this.
    at = data.find(rec.ball_pos.tobytes()[:64]) + 100
    data[at] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match=r"ball_pos: unreadable .*CRC"):
        load_recording(path)


def _event(kind: str, **fields: Any) -> list[dict[str, Any]]:
    return [{"t": 0.5, "kind": kind, **fields}]


@pytest.mark.parametrize(
    ("events", "message"),
    [
        (_event("serve", player=2), r"events\[0\] \(serve\).player: 2, expected a player index < 2"),
        (_event("serve", player=True), r"events\[0\] \(serve\).player"),
        (_event("bounce", side=2, pos=[0, 0, 0.78]), r"\(bounce\).side: 2, expected 0 or 1"),
        (_event("net", pos=[0, 0]), r"\(net\).pos: \[0, 0\], expected 3 finite numbers"),
        (_event("floor", pos=[0, 0, float("nan")]), r"\(floor\).pos"),
        (_event("fault", player=0, reason=3), r"\(fault\).reason: 3, expected a string"),
        (_event("point", winner=0, score=[1, -1], games=[0, 0], reason="x"), r"\(point\).score"),
        (_event("void"), r"\(void\): missing 'reason'"),
        (
            [{"t": 0.6, "kind": "let"}, {"t": 0.5, "kind": "let"}],
            r"events\[1\] \(let\).t: 0.5 is earlier than the previous event",
        ),
        ("nope", r"events: expected a list"),
        ([{"t": 0.5, "kind": "void", "reason": object()}], r"\(void\).reason"),
    ],
)
def test_validate_rejects_bad_events(events: Any, message: str) -> None:
    with pytest.raises(RecordingError, match=message):
        make_recording(events=events).validate()


def test_validate_accepts_a_hit_without_target_or_skill() -> None:
    hit = _event("hit", player=1, pos=[0.0] * 3, vel_in=[0.0] * 3, vel_out=[1.0] * 3, target=None, skill=None)
    make_recording(events=hit).validate()


def test_validate_rejects_bad_player_meta() -> None:
    rec = make_recording()
    rec.meta["players"][1]["handedness"] = "ambi"
    with pytest.raises(RecordingError, match=r"meta.players\[1\].handedness"):
        rec.validate()
    rec.meta["players"][1]["handedness"] = "left"
    rec.meta["players"][0]["kind"] = "robot"
    with pytest.raises(RecordingError, match=r"meta.players\[0\].kind"):
        rec.validate()


def test_validate_rejects_meta_that_is_not_json() -> None:
    rec = make_recording()
    rec.meta["settings"]["callback"] = print
    with pytest.raises(RecordingError, match="meta: not JSON-serialisable"):
        rec.validate()


def test_non_numeric_array_is_a_recording_error() -> None:
    rec = make_recording()
    with pytest.raises(RecordingError, match="ball_vel: not convertible"):
        dataclasses.replace(rec, ball_vel=[["a", "b", "c"]])
