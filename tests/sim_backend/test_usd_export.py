"""USD export: stage settings, prims and time samples against the synthetic recording's analytic motion."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom

from sim_backend.io.usd_export import export_usd
from sim_backend.world.dimensions import BALL, PADDLE
from tests.sim_backend.test_recording import (
    BODY_NAMES,
    ball_pos_at,
    ball_quat_at,
    body_pose_at,
    make_recording,
)

N_FRAMES = 240


def local_pose(stage: Usd.Stage, path: str, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Translate and (w, x, y, z) orient of the Xform at `path` at time code k."""
    ops = {op.GetOpType(): op for op in UsdGeom.Xformable(stage.GetPrimAtPath(path)).GetOrderedXformOps()}
    t = ops[UsdGeom.XformOp.TypeTranslate].Get(k)
    q = ops[UsdGeom.XformOp.TypeOrient].Get(k)
    assert isinstance(q, Gf.Quatf)
    return np.array(t), np.array([q.GetReal(), *q.GetImaginary()])


def same_rotation(q: np.ndarray, expected: np.ndarray) -> bool:
    # q and -q are the same rotation.
    return min(np.abs(q - expected).max(), np.abs(q + expected).max()) < 1e-6


@pytest.fixture(scope="module")
def stage(tmp_path_factory: pytest.TempPathFactory) -> Usd.Stage:
    path = export_usd(make_recording(N_FRAMES), tmp_path_factory.mktemp("usd") / "match.usda")
    return Usd.Stage.Open(str(path))


def test_stage_settings(stage: Usd.Stage) -> None:
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == 120.0
    assert stage.GetFramesPerSecond() == 120.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, N_FRAMES - 1)
    assert stage.GetDefaultPrim().GetPath() == "/World"


@pytest.mark.parametrize("k", [0, 1, 37, 120, N_FRAMES - 1])
def test_ball_follows_the_parabola(stage: Usd.Stage, k: int) -> None:
    t = np.array([0.25 + k / 120.0])
    pos, quat = local_pose(stage, "/World/Ball", k)
    np.testing.assert_allclose(pos, ball_pos_at(t)[0], rtol=0, atol=1e-6)
    assert same_rotation(quat, ball_quat_at(t)[0])
    # Time codes are frames: a sample per frame, none held over between them.
    assert (
        stage.GetPrimAtPath("/World/Ball").GetAttribute("xformOp:translate").GetNumTimeSamples() == N_FRAMES
    )


def test_bodies_follow_their_circles(stage: Usd.Stage) -> None:
    for b, name in enumerate(BODY_NAMES):
        path = f"/World/Player0/Bodies/{name}"
        assert stage.GetPrimAtPath(path).GetCustomDataByKey("sim_backend:body_name") == name
        sphere = UsdGeom.Sphere(stage.GetPrimAtPath(f"{path}/Sphere"))
        assert sphere.GetRadiusAttr().Get() == 0.05
        for k in (0, 100, 200):
            expected_pos, expected_quat = body_pose_at(b, np.array([0.25 + k / 120.0]))
            pos, quat = local_pose(stage, path, k)
            np.testing.assert_allclose(pos, expected_pos[0], rtol=0, atol=1e-6)
            assert same_rotation(quat, expected_quat[0])
    # The floating player's padded body rows are not exported.
    assert not stage.GetPrimAtPath("/World/Player1/Bodies")


def test_scene_geometry(stage: Usd.Stage) -> None:
    ball = UsdGeom.Sphere(stage.GetPrimAtPath("/World/Ball/Sphere"))
    assert ball.GetRadiusAttr().Get() == pytest.approx(BALL.radius_m)
    for i in (0, 1):
        blade = UsdGeom.Cylinder(stage.GetPrimAtPath(f"/World/Player{i}/Paddle/Blade"))
        assert blade.GetAxisAttr().Get() == UsdGeom.Tokens.z
        assert blade.GetRadiusAttr().Get() == pytest.approx(PADDLE.blade_radius_m)
        assert blade.GetHeightAttr().Get() == pytest.approx(2 * PADDLE.blade_half_thickness_m)
    top = UsdGeom.Cube(stage.GetPrimAtPath("/World/Table/Top"))
    box = top.ComputeWorldBound(Usd.TimeCode.Default(), UsdGeom.Tokens.default_).ComputeAlignedRange()
    np.testing.assert_allclose(np.array(box.GetMax()), [1.37, 0.7625, 0.76], atol=1e-6)
    assert stage.GetPrimAtPath("/World/Table/Net").IsA(UsdGeom.Cube)


def test_paddle_pose(stage: Usd.Stage) -> None:
    rec = make_recording(N_FRAMES)
    for i in (0, 1):
        pos, quat = local_pose(stage, f"/World/Player{i}/Paddle", 50)
        np.testing.assert_allclose(pos, rec.paddle_pos[i, 50], rtol=0, atol=1e-6)
        assert same_rotation(quat, rec.paddle_quat[i, 50])


@pytest.mark.parametrize("suffix", [".usdc", ".usd"])
def test_binary_export_is_atomic_and_reopens(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"match{suffix}"
    path.write_text("previous export")
    export_usd(make_recording(N_FRAMES), path)
    assert os.listdir(tmp_path) == [path.name]
    assert path.read_bytes()[:8] == b"PXR-USDC"
    pos, _ = local_pose(Usd.Stage.Open(str(path)), "/World/Ball", 10)
    np.testing.assert_allclose(pos, ball_pos_at(np.array([0.25 + 10 / 120.0]))[0], rtol=0, atol=1e-6)


def test_rejects_a_non_usd_suffix(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="must end in one of"):
        export_usd(make_recording(N_FRAMES), tmp_path / "match.abc")
    assert os.listdir(tmp_path) == []


def test_missing_usd_core_says_how_to_install(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pxr", None)
    with pytest.raises(ImportError, match="pip install usd-core"):
        export_usd(make_recording(N_FRAMES), tmp_path / "match.usda")
