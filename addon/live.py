"""Play Live: you hold one side's paddle with the mouse in the 3D viewport, the agent plays the other.

The match runs in the simulation's child process (worker.LiveJob, sim_backend.match.live), held to the
wall clock; this side sends it the paddle's pose as the mouse moves and shows each frame it sends back
on the add-on's own objects (ball, paddles, built-in players). The paddle is where the mouse's ray
meets a vertical plane behind your end line (sim_backend.io.live.pose_on_plane), its forehand face
toward the net: the wheel moves the plane nearer or farther, Ctrl+wheel tilts the face, Shift+wheel
turns it. Where Blender's VR session is running, the controller in the playing hand drives the paddle
instead (its grip pose, held as a shakehand paddle: sim_backend.io.live.controller_paddle). Esc ends: the
point in play is voided, the recording is saved and baked like a simulated one.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from types import SimpleNamespace

import bpy
import numpy as np

from . import bake, rig, scene_parts, worker
from .backend import ensure_sim_backend

LIVE_KIND = "live"
DEPTH_STEP_M = 0.05
TURN_STEP_RAD = math.radians(5.0)
DEPTH_RANGE_M = (0.0, 1.5)
TILT_RANGE_RAD = (math.radians(-60.0), math.radians(60.0))
YAW_RANGE_RAD = (math.radians(-70.0), math.radians(70.0))


def live_side(settings) -> int | None:
    """The side you play (the one player whose kind is Person (live)); None when there is not exactly one."""
    sides = [i for i, p in enumerate((settings.player_0, settings.player_1)) if p.kind == LIVE_KIND]
    return sides[0] if len(sides) == 1 else None


class LiveControls:
    """The mouse's paddle: the plane's depth behind the end line and the face's tilt and turn (the wheel)."""

    def __init__(self, side: int) -> None:
        ensure_sim_backend()
        from sim_backend.io.live import LIVE_DEPTH_M

        self.side = side
        self.depth_m = LIVE_DEPTH_M
        self.tilt_rad = 0.0
        self.yaw_rad = 0.0

    def wheel(self, steps: int, ctrl: bool = False, shift: bool = False) -> None:
        """`steps` notches of the wheel (up > 0): depth (farther from the table), with Ctrl tilt, with Shift turn."""
        if ctrl:
            self.tilt_rad = min(
                max(self.tilt_rad + steps * TURN_STEP_RAD, TILT_RANGE_RAD[0]), TILT_RANGE_RAD[1]
            )
        elif shift:
            self.yaw_rad = min(max(self.yaw_rad + steps * TURN_STEP_RAD, YAW_RANGE_RAD[0]), YAW_RANGE_RAD[1])
        else:
            self.depth_m = min(max(self.depth_m + steps * DEPTH_STEP_M, DEPTH_RANGE_M[0]), DEPTH_RANGE_M[1])

    def pose(self, origin, direction):
        """The paddle's pose for the mouse's ray (world), or None where the ray misses the plane."""
        from sim_backend.io.live import pose_on_plane

        return pose_on_plane(
            tuple(origin), tuple(direction), self.side, self.depth_m, self.tilt_rad, self.yaw_rad
        )


class LiveView:
    """Shows the live match's frames on the add-on's objects: ball, paddles and built-in players."""

    def __init__(self, scene: bpy.types.Scene, meta: dict, first: dict) -> None:
        self.scene = scene
        self.meta = meta
        self.ball = scene_parts.ball(scene, float(meta["arena"]["ball"]["radius_m"]))
        self.paddles = [
            scene_parts.paddle(scene, p, meta["arena"]["paddle"]) for p in range(len(meta["players"]))
        ]
        self._first = first
        self.rigs: dict[int, tuple[bpy.types.Object, dict, np.ndarray]] = {}
        for p, info in enumerate(meta["players"]):
            if info["kind"] == "humanoid" and info["body_names"]:
                rec = self._frames(first, first)
                arm = bake._builtin_rig(scene, rec, p)
                self.rigs[p] = (arm, dict(rig.BONE_MAPS["BUILTIN"]), rig.zero_pose(rec, p).facing)
        self.shown = 0

    def _frames(self, first: dict, now: dict) -> SimpleNamespace:
        """The two frames (the match's first, for the rigs' rest, and now) as bake.bone_channels reads them."""
        n = len(self.meta["players"])
        n_bodies = max([len(b) for b in first["bodies"]] + [1])
        pos = np.zeros((n, 2, n_bodies, 3))
        quat = np.zeros((n, 2, n_bodies, 4))
        quat[..., 0] = 1.0
        for k, frame in enumerate((first, now)):
            for p, rows in enumerate(frame["bodies"]):
                if rows:
                    a = np.asarray(rows, float)
                    pos[p, k, : len(a)] = a[:, 0:3]
                    quat[p, k, : len(a)] = a[:, 3:7]
        return SimpleNamespace(meta=self.meta, body_pos=pos, body_quat=quat)

    def apply(self, frame: dict) -> None:
        """Put the ball, the paddles and the players where `frame` has them."""
        b = frame["ball"]
        self.ball.location = b[0:3]
        self.ball.rotation_quaternion = b[3:7]
        for obj, row in zip(self.paddles, frame["paddles"], strict=True):
            obj.location = row[0:3]
            obj.rotation_quaternion = row[3:7]
        if self.rigs:
            rec = self._frames(self._first, frame)
            for p, (arm, bone_map, facing) in self.rigs.items():
                for bone, (quats, loc) in bake.bone_channels(rec, p, arm, bone_map, facing).items():
                    pb = arm.pose.bones[bone]
                    pb.rotation_quaternion = quats[-1]
                    if loc is not None:
                        pb.location = loc[-1]
        self.shown += 1


def live_request(settings, props_module) -> dict:
    """The simulation request with the live side as a person whose poses come live (and many points:
    the match goes on until Esc or until it is won)."""
    ensure_sim_backend()
    from sim_backend.settings import LIVE_POSES

    request = props_module.settings_request(settings)
    for p in request["players"]:
        if p["kind"] == LIVE_KIND:
            p["kind"] = "person"
            p["poses"] = LIVE_POSES
    return request


class LiveSession:
    """One live match as the operator drives it: `mouse` or `controller` for the person's paddle, `stop` for
    Esc, `tick` on the timer, which says when the child has saved the recording (`job.result`) or failed
    (`job.error`)."""

    def __init__(
        self, context: bpy.types.Context, request: dict, out: Path, side: int, hand: str = "right"
    ) -> None:
        self.scene = context.scene
        self.hand = hand
        self.controller_poses = 0  # poses from a VR controller
        self.refused = 0  # controller poses outside the arena
        self.controls = LiveControls(side)
        self.job = worker.LiveJob(request, out)
        self.view: LiveView | None = None
        self.ending = False
        self.poses_sent = 0
        self._shown_at: list[float] = []
        self._last: dict | None = None

    def start(self) -> None:
        self.job.start()

    def mouse(self, origin, direction) -> bool:
        """The mouse's ray (world): the paddle follows it; False where it misses the plane."""
        pose = self.controls.pose(origin, direction)
        if pose is None:
            return False
        self.job.send_pose(*pose)
        self.poses_sent += 1
        return True

    def controller(self, location, rotation) -> bool:
        """A VR controller's grip pose (world): the paddle held in it follows; False where it is outside the arena."""
        from sim_backend.io.live import checked_pose, controller_paddle

        pos, quat = controller_paddle(tuple(location), tuple(rotation), self.hand)
        try:
            checked_pose(pos, quat)
        except ValueError:
            self.refused += 1
            return False
        self.job.send_pose(pos, quat)
        self.poses_sent += 1
        self.controller_poses += 1
        return True

    def stop(self) -> None:
        """Esc: the child voids the point in play and saves the recording."""
        self.ending = True
        self.job.stop()

    def tick(self) -> bool:
        """Take in the child's frames and show the latest; True once the child has finished."""
        done = self.job.poll()
        frame = self.job.frame
        if frame is not None and self.job.meta is not None:
            if self.view is None:
                # The rigs' rest from the match's first frame, not the latest: a first tick that comes late
                # (a busy interface) would otherwise build them from a later pose, and the bake afterwards,
                # from the recording's frame 0, would replace them.
                self.view = LiveView(self.scene, self.job.meta, self.job.first)
            if self.view.shown == 0 or frame is not self._last:
                self.view.apply(frame)
                self._shown_at.append(time.monotonic())
                del self._shown_at[:-60]
        self._last = frame
        return done

    def fps(self) -> float:
        """Frames shown per second over the last (up to) 60."""
        times = self._shown_at
        return 0.0 if len(times) < 2 else (len(times) - 1) / max(times[-1] - times[0], 1e-9)

    def status(self) -> str:
        frame = self.job.frame
        if frame is None:
            return "Play Live: starting the match…"
        score = frame["score"]
        games = f"games {score['games'][0]}-{score['games'][1]}, " if any(score["games"]) else ""
        return (
            f"Play Live: {games}points {score['points'][0]}-{score['points'][1]}, {self.fps():.0f} fps, "
            f"{1000 * max(frame['lag_s'], 0.0):.0f} ms behind; wheel depth, Ctrl+wheel tilt, "
            "Shift+wheel turn; Esc ends"
        )


def xr_running(context) -> bool:
    """Whether Blender's VR session runs (its controllers then drive the paddle)."""
    state = getattr(context.window_manager, "xr_session_state", None)
    try:
        return state is not None and bool(bpy.types.XrSessionState.is_running(context))
    except (AttributeError, RuntimeError, TypeError):
        return False


def read_controller(context, session: LiveSession) -> bool:
    """Send the playing hand's controller pose where the VR session runs and knows it."""
    if not xr_running(context):
        return False
    state = context.window_manager.xr_session_state
    index = 1 if session.hand == "right" else 0  # Blender's default VR action map: left hand first
    location = tuple(state.controller_grip_location_get(context, index))
    rotation = tuple(state.controller_grip_rotation_get(context, index))
    if not any(location) or not any(rotation):  # no pose yet (the controller's actions are not set up)
        return False
    return session.controller(location, rotation)


def _window_region(area):
    return next((r for r in area.regions if r.type == "WINDOW"), None)


class TABLETENNIS_OT_play_live(bpy.types.Operator):
    """Play the Person (live) side with the mouse in this 3D viewport against the other player (Esc ends; the play is recorded and baked)"""

    bl_idname = "tabletennis.play_live"
    bl_label = "Play Live"
    bl_options = {"REGISTER"}

    _session: LiveSession | None = None
    _timer = None

    @classmethod
    def poll(cls, context):
        return context.area is not None and context.area.type == "VIEW_3D"

    def invoke(self, context, event):
        from . import ops, props

        settings = context.scene.tabletennis
        side = live_side(settings)
        problems = ops.simulate_problems(settings, live=True)
        if side is None:
            problems.insert(0, "Play Live needs exactly one player of kind Person (live)")
        if bpy.app.background:
            problems.append("Play Live needs Blender's interface (it reads the mouse)")
        if problems:
            settings.status = "Cannot play live: " + "; ".join(problems)
            self.report({"ERROR"}, settings.status)
            return {"CANCELLED"}
        hand = (settings.player_0, settings.player_1)[side].handedness
        self._session = LiveSession(
            context, live_request(settings, props), ops.recording_path(settings), side, hand
        )
        self._session.start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(1 / 60, window=context.window)
        wm.modal_handler_add(self)
        settings.status = self._session.status()
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        session = self._session
        settings = context.scene.tabletennis
        if event.type == "ESC" and event.value == "PRESS" and not session.ending:
            session.stop()
            return {"RUNNING_MODAL"}
        if event.type == "MOUSEMOVE" and not session.ending:
            region = _window_region(context.area)
            if region is not None and region.data is not None:
                from bpy_extras import view3d_utils

                xy = (event.mouse_x - region.x, event.mouse_y - region.y)
                origin = view3d_utils.region_2d_to_origin_3d(region, region.data, xy)
                direction = view3d_utils.region_2d_to_vector_3d(region, region.data, xy)
                session.mouse(origin, direction)
            return {"RUNNING_MODAL"}
        if event.type in ("WHEELUPMOUSE", "WHEELDOWNMOUSE") and not session.ending:
            session.controls.wheel(1 if event.type == "WHEELUPMOUSE" else -1, event.ctrl, event.shift)
            return {"RUNNING_MODAL"}
        if event.type != "TIMER":
            return {"RUNNING_MODAL"} if event.type in ("LEFTMOUSE", "RIGHTMOUSE") else {"PASS_THROUGH"}
        if not session.ending:
            read_controller(context, session)
        done = session.tick()
        context.workspace.status_text_set(session.status())
        context.area.tag_redraw()
        if not done:
            return {"RUNNING_MODAL"}
        context.window_manager.event_timer_remove(self._timer)
        context.workspace.status_text_set(None)
        if session.job.error:
            settings.status = f"Live play failed: {session.job.error}"
            self.report({"ERROR"}, settings.status)
            return {"CANCELLED"}
        finish(context, session)
        return {"FINISHED"}


def finish(context, session: LiveSession) -> None:
    """After the child saved the recording: status and, where the settings say so, the bake."""
    settings = context.scene.tabletennis
    settings.progress = 1.0
    played = f"Played live: {session.job.result.name} ({session.poses_sent} mouse poses)"
    settings.status = played
    if settings.bake_after_simulate:
        bpy.ops.tabletennis.bake()
        settings.status = f"{played}; {settings.status}"


CLASSES = (TABLETENNIS_OT_play_live,)
