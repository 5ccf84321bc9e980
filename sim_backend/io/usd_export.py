"""Export a Recording as an animated USD stage (z up, metres), e.g. for Blender or usdview.

Time code k is frame k, at rec.time[0] + k / rate_hz; timeCodesPerSecond = framesPerSecond = rate_hz.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sim_backend.io.atomic import atomic_write
from sim_backend.io.recording import Recording

if TYPE_CHECKING:
    from pxr import Usd

USD_SUFFIXES = (".usda", ".usd", ".usdc")

BALL_RGB = (1.0, 0.55, 0.1)
TABLE_RGB = (0.05, 0.25, 0.45)
NET_RGB = (0.9, 0.9, 0.9)
BLADE_RGB = (0.75, 0.08, 0.08)
HANDLE_RGB = (0.78, 0.6, 0.38)
BODY_RGB = (0.6, 0.6, 0.65)


def _require_pxr() -> None:
    try:
        import pxr  # noqa: F401
    except ImportError as e:
        raise ImportError("USD export needs the USD Python bindings: pip install usd-core") from e


def _gprim(stage: Usd.Stage, path: str, kind: str, rgb: tuple[float, float, float], **attrs: Any) -> Any:
    """Define a Sphere/Cylinder/Cube at `path` with a display colour and the given schema attributes."""
    from pxr import UsdGeom

    prim = getattr(UsdGeom, kind).Define(stage, path)
    prim.CreateDisplayColorAttr([rgb])
    for name, value in attrs.items():
        getattr(prim, f"Create{name}Attr")(value)
    return prim


def _static_box(
    stage: Usd.Stage,
    path: str,
    rgb: tuple[float, float, float],
    centre: tuple[float, ...],
    size: tuple[float, ...],
) -> None:
    """A unit Cube moved to `centre` and scaled to `size` (full extents, metres)."""
    from pxr import Gf

    cube = _gprim(stage, path, "Cube", rgb, Size=1.0)
    cube.AddTranslateOp().Set(Gf.Vec3d(*centre))
    cube.AddScaleOp().Set(Gf.Vec3f(*size))


def _animated_xform(stage: Usd.Stage, path: str) -> tuple[Any, Any]:
    """An Xform with translate and orient ops; returns the two attributes' scene paths."""
    from pxr import UsdGeom

    xform = UsdGeom.Xform.Define(stage, path)
    translate = xform.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble)
    orient = xform.AddOrientOp(UsdGeom.XformOp.PrecisionFloat)
    return translate.GetAttr().GetPath(), orient.GetAttr().GetPath()


def _unique_identifiers(names: list[str]) -> list[str]:
    """Valid, distinct prim names for (MuJoCo) body names."""
    from pxr import Tf

    out: list[str] = []
    for name in names:
        ident = base = Tf.MakeValidIdentifier(name)
        n = 1
        while ident in out:
            ident = f"{base}_{n}"
            n += 1
        out.append(ident)
    return out


def _write_table(stage: Usd.Stage, arena: dict[str, Any]) -> None:
    table, net = arena["table"], arena["net"]
    top_z = table["surface_z_m"] - table["top_thickness_m"] / 2
    _static_box(
        stage,
        "/World/Table/Top",
        TABLE_RGB,
        (0.0, 0.0, top_z),
        (table["length_m"], table["width_m"], table["top_thickness_m"]),
    )
    net_length = table["width_m"] + 2 * net["overhang_m"]
    _static_box(
        stage,
        "/World/Table/Net",
        NET_RGB,
        (0.0, 0.0, table["surface_z_m"] + net["height_m"] / 2),
        (net["thickness_m"], net_length, net["height_m"]),
    )


def _build_stage(rec: Recording, body_radius_m: float) -> Usd.Stage:
    from pxr import Gf, Sdf, Usd, UsdGeom

    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(rec.rate_hz)
    stage.SetFramesPerSecond(rec.rate_hz)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(rec.n_frames - 1)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/World").GetPrim())

    arena = rec.meta["arena"]
    _write_table(stage, arena)

    # Each animated prim: (translate path, orient path, (T, 3) positions, (T, 4) w-x-y-z orientations).
    tracks = [(*_animated_xform(stage, "/World/Ball"), rec.ball_pos, rec.ball_quat)]
    _gprim(stage, "/World/Ball/Sphere", "Sphere", BALL_RGB, Radius=arena["ball"]["radius_m"])

    paddle = arena["paddle"]
    for i, player in enumerate(rec.meta["players"]):
        root = f"/World/Player{i}"
        UsdGeom.Xform.Define(stage, root)
        tracks.append((*_animated_xform(stage, f"{root}/Paddle"), rec.paddle_pos[i], rec.paddle_quat[i]))
        # Paddle frame contract: +z is the blade normal, the handle runs along -x.
        _gprim(
            stage,
            f"{root}/Paddle/Blade",
            "Cylinder",
            BLADE_RGB,
            Radius=paddle["blade_radius_m"],
            Height=2 * paddle["blade_half_thickness_m"],
            Axis=UsdGeom.Tokens.z,
        )
        _static_box(
            stage,
            f"{root}/Paddle/Handle",
            HANDLE_RGB,
            (-(paddle["blade_radius_m"] + paddle["handle_length_m"] / 2), 0.0, 0.0),
            (
                paddle["handle_length_m"],
                2 * paddle["handle_half_width_m"],
                2 * paddle["handle_half_thickness_m"],
            ),
        )
        names = list(player["body_names"])
        if names:
            UsdGeom.Xform.Define(stage, f"{root}/Bodies")
        # Only the named bodies: rows past len(body_names) are padding.
        for b, (name, ident) in enumerate(zip(names, _unique_identifiers(names), strict=True)):
            path = f"{root}/Bodies/{ident}"
            tracks.append((*_animated_xform(stage, path), rec.body_pos[i, :, b], rec.body_quat[i, :, b]))
            stage.GetPrimAtPath(path).SetCustomDataByKey("sim_backend:body_name", name)
            _gprim(stage, f"{path}/Sphere", "Sphere", BODY_RGB, Radius=body_radius_m)

    # Hundreds of thousands of samples: write them on the layer directly inside one change block,
    # which defers change processing to the end (seconds instead of minutes through the Usd API).
    layer = stage.GetRootLayer()
    with Sdf.ChangeBlock():
        for translate, orient, pos, quat in tracks:
            for k, (p, q) in enumerate(zip(pos.tolist(), quat.tolist(), strict=True)):
                layer.SetTimeSample(translate, k, Gf.Vec3d(*p))
                layer.SetTimeSample(orient, k, Gf.Quatf(*q))
    return stage


def export_usd(rec: Recording, path: str | os.PathLike[str], *, body_radius_m: float = 0.05) -> Path:
    """Validate `rec` and write it to `path` (.usda text, .usd/.usdc binary) atomically. Returns the path."""
    _require_pxr()
    path = Path(path)
    if path.suffix not in USD_SUFFIXES:
        raise ValueError(f"{path}: USD file name must end in one of {USD_SUFFIXES}")
    rec.validate()
    stage = _build_stage(rec, body_radius_m)

    # USD picks the file format from the extension, so the temp file keeps the target's suffix.
    with atomic_write(path, suffix=path.suffix) as tmp:
        if not stage.GetRootLayer().Export(str(tmp)):
            raise OSError(f"{path}: USD export failed")
    return path
