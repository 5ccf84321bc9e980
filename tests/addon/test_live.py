"""Play Live: the mouse's paddle against a whole-body humanoid, played in the child process, shown on the
scene's objects while it plays, then recorded and baked.

The operator is driven by synthetic events (its `modal` with timer, wheel and Esc events; the mouse's ray
given as a camera ray, since a background Blender has no viewport to cast it). Checks are against the
poses the test gives (a ray meeting the plane, by hand) and the frames the child sent.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from types import SimpleNamespace

import bpy
import numpy as np
import pytest

from tests.addon.helpers import bake_strips, load


def _module(name: str):
    return sys.modules[next(n for n in sys.modules if n.endswith(f"tabletennis_sim.addon.{name}"))]


def _event(kind: str, **keys) -> SimpleNamespace:
    return SimpleNamespace(type=kind, value=keys.pop("value", "PRESS"), ctrl=False, shift=False, **keys)


def test_simulate_refuses_a_live_player(scene) -> None:
    scene.tabletennis.player_0.kind = "live"
    with pytest.raises(RuntimeError, match="player 0 is a Person \\(live\\): play it with Play Live"):
        bpy.ops.tabletennis.simulate()


def test_a_live_match_is_shown_while_it_plays_then_recorded_and_baked(
    scene, tmp_path: Path, monkeypatch
) -> None:
    """The mouse's paddle for 2.5 s, then a VR controller's (a stand-in for Blender's VR session state),
    against a whole-body humanoid that serves; Esc after 4.5 s."""
    live, props = _module("live"), _module("props")
    bpy.ops.tabletennis.create_arena()
    s = scene.tabletennis
    s.player_0.kind = "live"
    s.player_1.kind = "humanoid"
    s.player_1.controller = "WBC"
    s.first_server = 1
    s.points = 50
    s.recording_path = str(tmp_path / "live.npz")
    s.bake_after_simulate = True
    assert live.live_side(s) == 0
    session = live.LiveSession(bpy.context, live.live_request(s, props), tmp_path / "live.npz", 0)
    operator = SimpleNamespace(_session=session, _timer=None, report=lambda *a: None)
    grip = ((-1.9, 0.95, 1.0), (1.0, 0.0, 0.0, 0.0))  # the right hand's grip pose, blade hanging down
    xr = SimpleNamespace(
        controller_grip_location_get=lambda ctx, index: grip[0] if index == 1 else (0.0, 0.0, 0.0),
        controller_grip_rotation_get=lambda ctx, index: grip[1] if index == 1 else (0.0, 0.0, 0.0, 0.0),
    )
    window_manager = SimpleNamespace(event_timer_remove=lambda timer: None, xr_session_state=None)
    context = SimpleNamespace(
        scene=scene,
        area=SimpleNamespace(tag_redraw=lambda: None, regions=[]),
        workspace=SimpleNamespace(status_text_set=lambda text: None),
        window_manager=window_manager,
    )
    monkeypatch.setattr(live, "xr_running", lambda ctx: ctx.window_manager.xr_session_state is not None)
    modal = live.TABLETENNIS_OT_play_live.modal
    # Two notches of the wheel: the plane 0.1 m farther from the end line than the start's.
    depth = session.controls.depth_m
    for _ in range(2):
        assert modal(operator, context, _event("WHEELUPMOUSE")) == {"RUNNING_MODAL"}
    assert session.controls.depth_m == pytest.approx(depth + 0.1)
    x_plane = -(scene_half_length() + depth + 0.1)
    # A camera behind the person's end looking at a point wide of the table (the serves pass it by).
    camera = np.array([-4.0, 0.0, 1.6])
    goal = np.array([x_plane, 0.95, 1.05])
    session.start()
    started = time.monotonic()
    # A busy interface: its first tick comes after the child has sent several frames (the rigs' rest must
    # still come from the match's first frame, or the bake afterwards replaces the rigs).
    while session.job.frames_seen < 5:
        assert time.monotonic() - started < 120, "the live match sent no frames"
        session.job.poll()
        time.sleep(0.01)
    shown_paddle, shown_pelvis = [], []
    result = {"RUNNING_MODAL"}
    while result == {"RUNNING_MODAL"}:
        assert time.monotonic() - started < 120, "the live match did not end"
        if not session.ending and window_manager.xr_session_state is None:
            assert session.mouse(camera, goal - camera)
        result = modal(operator, context, _event("TIMER"))
        view, frame = session.view, session.job.frame
        if result == {"RUNNING_MODAL"} and view is not None and frame is not None and frame["t"] > 1.0:
            bpy.context.view_layer.update()
            shown_paddle.append(
                (np.array(view.paddles[0].matrix_world.translation), frame["paddles"][0][0:3])
            )
            arm = view.rigs[1][0]
            names = session.job.meta["players"][1]["body_names"]
            pelvis = np.array(frame["bodies"][1][names.index("pelvis")][0:3])
            shown_pelvis.append((np.array(arm.matrix_world @ arm.pose.bones["pelvis"].head), pelvis))
            if frame["t"] > 2.5 and window_manager.xr_session_state is None:
                window_manager.xr_session_state = xr  # the VR session starts: its controller drives now
            if frame["t"] > 4.5 and not session.ending:
                assert modal(operator, context, _event("ESC")) == {"RUNNING_MODAL"}
        time.sleep(1 / 60)
    assert result == {"FINISHED"}, s.status
    assert session.job.error is None
    # While it played: the paddle object where the child's frame had it, the rig's pelvis on the body's.
    assert len(shown_paddle) > 30
    for shown, sent in shown_paddle:
        np.testing.assert_allclose(shown, sent, atol=1e-4)
    for shown, sent in shown_pelvis:
        np.testing.assert_allclose(shown, sent, atol=0.01)
    # The simulated paddle settled on the mouse's pose (the ray meets the plane at `goal`, by construction),
    # then on the controller's: the blade's centre 0.126 m below the grip (half the handle, the blade's radius).
    held = np.array([grip[0][0], grip[0][1], grip[0][2] - 0.126])
    np.testing.assert_allclose(shown_paddle[-1][1], held, atol=0.01)
    assert session.controller_poses > 10
    rec = load(tmp_path / "live.npz")
    assert rec.meta["players"][0]["kind"] == "person" and rec.meta["players"][1]["kind"] == "humanoid"
    assert any(e["kind"] == "serve" and e["player"] == 1 for e in rec.events)
    mouse = (rec.time > 1.0) & (rec.time < 2.4)
    err = np.linalg.norm(rec.paddle_pos[0][mouse] - goal, axis=1)
    assert mouse.sum() > 100 and float(np.median(err)) < 0.01
    vr = rec.time > 3.0
    err = np.linalg.norm(rec.paddle_pos[0][vr] - held, axis=1)
    assert vr.sum() > 100 and float(np.median(err)) < 0.01
    # Baked like a simulated match, onto the same built-in rig the live view posed.
    assert bake_strips(bpy.data.objects["TT Ball"]), s.status
    assert session.view.rigs[1][0].name == "TT Player 1"
    assert s.status.startswith("Played live")


def scene_half_length() -> float:
    return float(sys.modules["sim_backend.world.dimensions"].TABLE.half_length_m)
