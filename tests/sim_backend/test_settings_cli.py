"""Settings validation and the command line: bad input is refused by name and leaves no file behind.

Expectations are the documented contracts (settings.py docstrings, docs/recording.md): each invalid
field raises SettingsError whose message starts with the field's name; the CLI exits non-zero with a
message naming the problem and writes nothing; good input gives files that numpy, pxr and PIL open.
"""

from __future__ import annotations

import json
import math
import os
import re
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from sim_backend.cli import main
from sim_backend.io.recording import load_recording
from sim_backend.settings import MatchSettings, PlayerSpec, SettingsError, Shot, load_shots

ROOT = Path(__file__).resolve().parents[2]
NAN = float("nan")


# ---- settings -----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mode": "tournament"}, "mode"),
        ({"mode": "Rally"}, "mode"),
        ({"points": 0}, "points"),
        ({"points": -3}, "points"),
        ({"points": NAN}, "points"),
        ({"points": 2.5}, "points"),
        ({"points": "5"}, "points"),
        ({"seed": -1}, "seed"),
        ({"seed": NAN}, "seed"),
        ({"n_games": 2}, "n_games"),
        ({"n_games": 0}, "n_games"),
        ({"n_games": -1}, "n_games"),
        ({"first_server": 2}, "first_server"),
        ({"rate_hz": NAN}, "rate_hz"),
        ({"rate_hz": 60.0}, "rate_hz"),
        ({"max_rally_s": -1.0}, "max_rally_s"),
        ({"between_points_s": math.inf}, "between_points_s"),
        ({"players": (PlayerSpec(),)}, "players"),
        ({"players": (PlayerSpec(kind="robot"), PlayerSpec())}, "players[0].kind"),
        ({"players": (PlayerSpec(), PlayerSpec(kind="Humanoid"))}, "players[1].kind"),
        ({"players": (PlayerSpec(), PlayerSpec(handedness="both"))}, "players[1].handedness"),
        ({"players": (PlayerSpec(height_m=2.5), PlayerSpec())}, "players[0].height_m"),
        ({"players": (PlayerSpec(height_m=-1.75), PlayerSpec())}, "players[0].height_m"),
        ({"players": (PlayerSpec(), PlayerSpec("humanoid", height_m=NAN))}, "players[1].height_m"),
        ({"players": (PlayerSpec(normal_noise_rad=-0.01), PlayerSpec())}, "players[0].normal_noise_rad"),
        ({"players": (PlayerSpec(speed_noise=NAN), PlayerSpec())}, "players[0].speed_noise"),
        ({"shots": (Shot("lob", (0.8, 0.0)),)}, "shots[0].skill"),
        (
            {"shots": (Shot("forehand_drive", (0.8, 0.0)), Shot("Forehand_Drive", (0.8, 0.0)))},
            "shots[1].skill",
        ),
        ({"shots": (Shot("forehand_drive", (1.5, 0.0)),)}, "shots[0].target"),  # beyond the end line
        ({"shots": (Shot("forehand_drive", (0.8, 0.8)),)}, "shots[0].target"),  # beyond the side line
        ({"shots": (Shot("forehand_drive", (0.0, 0.0)),)}, "shots[0].target"),  # on the net
        ({"shots": (Shot("forehand_drive", (NAN, 0.0)),)}, "shots[0].target"),
        ({"shots": (Shot("forehand_drive", (-0.8, 0.1), player=0),)}, "shots[0].target"),  # own half
        ({"shots": (Shot("forehand_drive", (0.8, 0.1), player=1),)}, "shots[0].target"),  # own half
        ({"shots": (Shot("forehand_drive", (0.8, 0.1), player=2),)}, "shots[0].player"),
    ],
)
def test_invalid_settings_name_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(SettingsError) as info:
        MatchSettings(**kwargs)
    assert str(info.value).startswith(field), str(info.value)


def test_valid_settings_pass() -> None:
    s = MatchSettings(
        mode="rally",
        points=3,
        n_games=5,
        seed=7,
        players=(PlayerSpec("humanoid", "left", 1.6), PlayerSpec(normal_noise_rad=0.0, speed_noise=0.0)),
        shots=(
            Shot("forehand_smash", (1.2, -0.7), 0),
            Shot("backhand_push", (-0.3, 0.7), 1),
            Shot("forehand_push", (-0.5, 0.0)),
        ),
    )
    d = s.to_dict()
    assert json.loads(json.dumps(d))["shots"][2] == {
        "skill": "forehand_push",
        "target": [-0.5, 0.0],
        "player": None,
    }


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('{"shots": [{"skill": "forehand_drive", "target": [3.0, 0.2]}]}', "shots[0].target"),
        ('{"shots": [{"skill": "forehand_drive", "target": [0.5]}]}', "shots[0].target"),
        ('{"shots": [{"skill": "lob", "target": [0.5, 0.2]}]}', "shots[0].skill"),
        ('{"shots": [{"target": [0.5, 0.2]}]}', "shots[0]"),
        ('{"shots": {"skill": "forehand_drive"}}', "shots file"),
        ("[1, 2", "not valid JSON"),
        (
            '{"shots": [{"skill": "forehand_drive", "target": [0.5, 0.2], "speed": "turbo"}]}',
            "shots[0].speed",
        ),
        ('{"shots": [{"skill": "forehand_drive", "target": [0.5, 0.2], "arc_m": "high"}]}', "shots[0].arc_m"),
        ('{"shots": [{"skill": "forehand_drive", "target": [0.5, 0.2], "arc_m": 2.0}]}', "shots[0].arc_m"),
        ('{"shots": [{"skill": "forehand_drive", "target": [0.5, 0.2], "hit": 1}]}', "shots[0].hit"),
        ('{"shots": [{"skill": "forehand_drive", "target": [0.5, 0.2], "spin": "curl"}]}', "shots[0].spin"),
    ],
)
def test_bad_shot_files_are_refused(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "shots.json"
    path.write_text(text)
    with pytest.raises(SettingsError, match=re.escape(message)):
        load_shots(path)


def test_shot_file_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "shots.json"
    path.write_text(json.dumps({"shots": [{"skill": "backhand_drive", "target": [0.7, -0.3], "player": 0}]}))
    assert load_shots(path) == (Shot("backhand_drive", (0.7, -0.3), 0),)
    path.write_text(json.dumps({"shots": [{"skill": "forehand_push", "target": [0.5, 0.1], "speed": "slow",
                                           "arc_m": 0.3, "hit": 4, "spin": "back"}]}))  # fmt: skip
    (shot,) = load_shots(path)
    assert shot == Shot("forehand_push", (0.5, 0.1), None, "slow", 0.3, 4, "back")
    assert MatchSettings(shots=(shot,)).to_dict()["shots"][0] == {
        "skill": "forehand_push", "target": [0.5, 0.1], "player": None, "speed": "slow", "arc_m": 0.3, "hit": 4,
        "spin": "back",
    }  # fmt: skip


# ---- command line -------------------------------------------------------------------------------------


def run_cli(args: list[str]) -> int:
    """main(), with argparse's exits turned into return codes."""
    try:
        return main([str(a) for a in args])
    except SystemExit as e:
        return int(e.code) if e.code is not None else 0


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    """A good one-point recording and broken copies of it."""
    d = tmp_path_factory.mktemp("inputs")
    good = d / "good.npz"
    assert run_cli(["simulate", "--points", "1", "--seed", "4", "--out", good, "--quiet"]) == 0
    data = good.read_bytes()
    (d / "garbage.npz").write_bytes(b"this is not a recording\n" * 10)
    (d / "truncated.npz").write_bytes(data[: len(data) // 2])
    # Flip bytes in the middle of ball_pos.npy's stored (uncompressed) data: a CRC failure.
    with zipfile.ZipFile(good) as z:
        info = z.getinfo("ball_pos.npy")
    name_len, extra_len = struct.unpack("<HH", data[info.header_offset + 26 : info.header_offset + 30])
    start = info.header_offset + 30 + name_len + extra_len
    corrupt = bytearray(data)
    for i in range(start + info.compress_size // 2, start + info.compress_size // 2 + 8):
        corrupt[i] ^= 0xFF
    (d / "crc.npz").write_bytes(bytes(corrupt))
    with np.load(good, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    meta = json.loads(str(arrays["meta"]))
    meta["format_version"] = 2
    arrays["meta"] = np.array(json.dumps(meta))
    with open(d / "v2.npz", "wb") as f:
        np.savez(f, **arrays)
    (d / "offtable.json").write_text(
        '{"shots": [{"skill": "forehand_drive", "target": [1.9, 0.0], "player": 0}]}'
    )
    (d / "broken.json").write_text('{"shots": [')
    return {p.stem: p for p in d.iterdir()}


def test_simulate_writes_a_valid_recording_and_info_prints_its_points(tmp_path: Path, capsys) -> None:
    out = tmp_path / "rec.npz"
    assert (
        run_cli(["simulate", "--mode", "match", "--points", "2", "--seed", "3", "--out", out, "--quiet"]) == 0
    )
    assert sorted(os.listdir(tmp_path)) == ["rec.npz"], "temporary files left behind"
    rec = load_recording(out)
    points = [e for e in rec.events if e["kind"] == "point"]
    assert len(points) == 2 and rec.meta["settings"]["seed"] == 3
    capsys.readouterr()
    assert run_cli(["info", out]) == 0
    text = capsys.readouterr().out
    assert re.search(r"^points: (\d+) ", text, re.M).group(1) == "2", text
    assert f"score: {points[-1]['score'][0]}-{points[-1]['score'][1]}" in text
    assert run_cli(["info", out, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["points"] == 2 and summary["recording"]["frames"] == rec.n_frames


BAD_INPUT = {
    "unknown mode": (["simulate", "--mode", "bogus", "--out", "{out}"], ["mode", "bogus"]),
    "NaN points": (["simulate", "--points", "nan", "--out", "{out}"], ["--points", "nan"]),
    "negative points": (["simulate", "--points", "-2", "--out", "{out}"], ["points", "-2"]),
    "even games": (["simulate", "--games", "2", "--out", "{out}"], ["n_games", "2"]),
    "negative seed": (["simulate", "--seed", "-1", "--out", "{out}"], ["seed", "-1"]),
    "unknown player kind": (["simulate", "--players", "floating,robot", "--out", "{out}"], ["kind", "robot"]),
    "one player": (["simulate", "--players", "floating", "--out", "{out}"], ["--players"]),
    "first server": (["simulate", "--first-server", "2", "--out", "{out}"], ["first_server"]),
    "off-table shot": (
        ["simulate", "--shots", "{offtable}", "--out", "{out}"],
        ["shots[0].target", "off the table"],
    ),
    "broken shots file": (["simulate", "--shots", "{broken}", "--out", "{out}"], ["not valid JSON"]),
    "missing shots file": (
        ["simulate", "--shots", "{dir}/none.json", "--out", "{out}"],
        ["none.json", "does not exist"],
    ),
    "bad USD name": (["simulate", "--out", "{out}", "--usd", "{dir}/x.txt"], ["--usd", "x.txt"]),
    "missing out dir": (["simulate", "--out", "{dir}/no/such/dir/x.npz"], ["--out", "does not exist"]),
    "missing recording": (["info", "{dir}/missing.npz"], ["missing.npz", "no such file"]),
    "garbage recording": (["info", "{garbage}"], ["garbage.npz", "not an .npz"]),
    "truncated recording": (["info", "{truncated}"], ["truncated.npz", "truncated"]),
    "corrupted member": (["info", "{crc}"], ["ball_pos", "CRC"]),
    "newer version": (["info", "{v2}"], ["format_version", "version 2"]),
    "export corrupted": (["export-usd", "{crc}", "{dir}/x.usdc"], ["ball_pos", "CRC"]),
    "export newer version": (["export-usd", "{v2}", "{dir}/x.usdc"], ["version 2"]),
    "export bad name": (["export-usd", "{good}", "{dir}/x.txt"], ["x.txt", ".usdc"]),
    "preview missing": (["preview", "{dir}/missing.npz", "{dir}/x.png"], ["no such file"]),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUT))
def test_bad_input_exits_nonzero_naming_the_problem_and_writes_nothing(
    tmp_path: Path, capsys, inputs: dict[str, Path], case: str
) -> None:
    args, words = BAD_INPUT[case]
    paths = {k: str(v) for k, v in inputs.items()} | {"dir": str(tmp_path), "out": str(tmp_path / "x.npz")}
    before = {p.name: p.stat().st_mtime_ns for p in inputs["good"].parent.iterdir()}
    code = run_cli([a.format(**paths) for a in args])
    err = capsys.readouterr().err
    assert code != 0, f"{case}: exit code 0"
    for word in words:
        assert word in err, f"{case}: {word!r} not in {err!r}"
    assert os.listdir(tmp_path) == [], f"{case}: left {os.listdir(tmp_path)}"
    assert {p.name: p.stat().st_mtime_ns for p in inputs["good"].parent.iterdir()} == before


def test_python_dash_m_subprocess(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "sim_backend"]
    ok = subprocess.run(
        [*cmd, "simulate", "--points", "1", "--seed", "5", "--out", "r.npz"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert ok.returncode == 0, ok.stderr
    assert "1 points -> r.npz" in ok.stderr
    assert sorted(os.listdir(tmp_path)) == ["r.npz"]
    assert len(load_recording(tmp_path / "r.npz").events_of("point")) == 1
    bad = subprocess.run(
        [*cmd, "simulate", "--mode", "bogus", "--out", "s.npz"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and "mode" in bad.stderr and "bogus" in bad.stderr
    assert sorted(os.listdir(tmp_path)) == ["r.npz"]


def test_export_usd_writes_a_stage_pxr_opens(tmp_path: Path, capsys, inputs: dict[str, Path]) -> None:
    from pxr import Usd, UsdGeom

    out = tmp_path / "m.usdc"
    assert run_cli(["export-usd", inputs["good"], out]) == 0
    assert sorted(os.listdir(tmp_path)) == ["m.usdc"]
    rec = load_recording(inputs["good"])
    stage = Usd.Stage.Open(str(out))
    assert stage is not None
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert stage.GetTimeCodesPerSecond() == rec.rate_hz
    ball = stage.GetPrimAtPath("/World/Ball")
    assert ball.IsValid() and stage.GetPrimAtPath("/World/Player1/Paddle").IsValid()
    translate = ball.GetAttribute("xformOp:translate")
    assert translate.GetNumTimeSamples() == rec.n_frames
    k = rec.n_frames // 2
    np.testing.assert_allclose(np.array(translate.Get(k)), rec.ball_pos[k], atol=1e-9)


def test_demo_writes_recording_usd_and_a_picture(tmp_path: Path) -> None:
    """In a fresh process: offscreen rendering picks its GL platform when mujoco is first imported
    (sim_backend chooses EGL only if it is imported first), and pytest has imported mujoco long before."""
    from PIL import Image
    from pxr import Usd

    out = tmp_path / "demo"
    run = subprocess.run(
        [sys.executable, "-m", "sim_backend", "demo", "--out", str(out), "--points", "1", "--quiet"],
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert sorted(os.listdir(out)) == ["match.npz", "match.png", "match.usdc"]
    rec = load_recording(out / "match.npz")
    assert len(rec.events_of("point")) == 1
    assert "points: 1 " in run.stdout
    assert Usd.Stage.Open(str(out / "match.usdc")) is not None
    image = np.asarray(Image.open(out / "match.png").convert("RGB"), dtype=float)
    assert image.shape[0] > 100 and image.shape[1] > 100
    assert image.std() > 5.0, "blank preview"


@pytest.mark.parametrize("height", ["0", "0.1"])
def test_a_toss_below_the_rules_minimum_is_refused_not_replaced(tmp_path, capsys, height):
    assert run_cli(["simulate", "--toss-height", height, "--out", tmp_path / "t.npz", "--quiet"]) != 0
    assert "toss_height_m" in capsys.readouterr().err
    assert not (tmp_path / "t.npz").exists()
