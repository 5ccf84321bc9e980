"""Scene properties: what to simulate, where the recording is, how to bake and render it."""

from __future__ import annotations

import math
import os

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from .backend import ensure_sim_backend

ensure_sim_backend()
# The skill table and the strategies are the backend's (numpy only: no MuJoCo in Blender's process).
from sim_backend.skill.catalog import SKILL_LABELS  # noqa: E402
from sim_backend.strategy.registry import STRATEGIES as BACKEND_STRATEGIES  # noqa: E402
from sim_backend.strategy.registry import strategy_problem  # noqa: E402

SKILLS = tuple((name, label, description) for name, (label, description) in SKILL_LABELS.items())
FACINGS = {"+X": (1.0, 0.0, 0.0), "-X": (-1.0, 0.0, 0.0), "+Y": (0.0, 1.0, 0.0), "-Y": (0.0, -1.0, 0.0)}


# The menu: every strategy the backend has; the learned ones are drawn greyed out (and refused by Simulate)
# when their bundle is not installed.
AVAILABLE_STRATEGIES = tuple(name for name in BACKEND_STRATEGIES if strategy_problem(name) is None)
STRATEGIES = tuple((info.name, info.label, info.description) for info in BACKEND_STRATEGIES.values())
LEARNED_STRATEGIES = tuple(name for name, info in BACKEND_STRATEGIES.items() if info.bundle is not None)
FRAME_RATES = (
    ("SCENE", "Scene's", "Keep the scene's own frame rate"),
    *(
        (str(f), f"{f} fps", f"Set the scene to {f} frames per second when baking")
        for f in (24, 25, 30, 50, 60, 120)
    ),
)


def _is_armature(_self, obj: bpy.types.Object) -> bool:
    return obj.type == "ARMATURE" and "tts_role" not in obj


HEIGHT_RANGE_M = (1.4, 2.1)  # the humanoid's heights the simulation builds
OUTPUT_FLOATS = ("progress",)  # set by the add-on itself
FLOAT_MAX = 3.4028234663852886e38  # an infinity set on a property without a range is stored as this


def is_number(value: float) -> bool:
    """Not NaN and not infinite (nor the largest float, where Blender stores an infinity)."""
    return math.isfinite(value) and abs(value) < FLOAT_MAX


def value_text(value: float) -> str:
    """A setting's value as the refusals show it: 'nan', 'inf' or '-inf' for those, else the number."""
    return f"{value:g}" if is_number(value) or math.isnan(value) else ("inf" if value > 0 else "-inf")


def non_finite(group: bpy.types.bpy_struct, owner: str) -> list[str]:
    """`owner: <Name> is nan; set a number` for each float setting of `group` (a property group, or an
    operator's properties) that is NaN or infinite. Blender turns an infinity into the property's range
    (the largest float where it has none) but lets NaN through to the simulation."""
    out = []
    for prop in group.bl_rna.properties:
        if prop.type != "FLOAT" or prop.identifier in OUTPUT_FLOATS:
            continue
        value = getattr(group, prop.identifier)
        values = list(value) if getattr(prop, "is_array", False) else [value]
        if not all(is_number(v) for v in values):
            out.append(f"{owner}: {prop.name} is {', '.join(value_text(v) for v in values)}; set a number")
    return out


def _is_users_object(_self, obj: bpy.types.Object) -> bool:
    # Not one the add-on made: a bake re-keys those (its own paddle would drive itself).
    return "tts_role" not in obj


def _is_empty(_self, obj: bpy.types.Object) -> bool:
    return obj.type == "EMPTY"


class TTS_PlayerSettings(bpy.types.PropertyGroup):
    """One player: kind, handedness and height for the simulation; the character to bake onto."""

    kind: EnumProperty(
        name="Kind",
        description="Who plays",
        items=(
            ("floating", "Floating paddle", "A paddle with no body, driven by the analytic racket planner"),
            (
                "humanoid",
                "Humanoid",
                "The simulated humanoid: plays strokes with its controller",
            ),
            (
                "person",
                "Person (object)",
                "A simulated paddle that follows an object of yours (keyed or constrained): your choreography "
                "strikes the ball physically and the other player answers it",
            ),
            (
                "live",
                "Person (live)",
                "You: a simulated paddle that follows your mouse in the 3D viewport while the match plays "
                "(Play Live; the wheel moves it nearer or farther, Ctrl+wheel tilts, Shift+wheel turns the face)",
            ),
        ),
        default="floating",
    )
    person_object: PointerProperty(
        name="Paddle object",
        description="Person (object): the object whose world motion drives the paddle, sampled at the "
        "simulation rate from the bake's first frame to the scene's end (origin at the blade's centre, local "
        "+Z the forehand face's normal); an object of yours, e.g. an empty in a character's hand",
        type=bpy.types.Object,
        poll=_is_users_object,
    )
    handedness: EnumProperty(
        name="Hand",
        description="The playing hand of a humanoid, or of a Person (live) in VR (its controller holds the paddle)",
        items=(("right", "Right", "Right-handed"), ("left", "Left", "Left-handed")),
        default="right",
    )
    height_m: FloatProperty(
        name="Height",
        description="Sole-to-head-top height of a humanoid, in metres",
        default=1.75,
        min=HEIGHT_RANGE_M[0],
        max=HEIGHT_RANGE_M[1],
        unit="LENGTH",
    )
    controller: EnumProperty(
        name="Controller",
        description="What drives a humanoid's joints",
        items=(
            (
                "SHIPPED",
                "Shipped tracker",
                "presets/controllers/tracker.npz: the learned tracking policy playing library strokes picked by ball control",
            ),
            (
                "WBC",
                "Whole-body controller",
                "Model-based: a QP per step turns stroke clips, footsteps and the planner's contact into joint "
                "torques (no external force); sim_backend.wbc",
            ),
            ("FILE", "Bundle file", "A tracking bundle (.npz) made by `python -m training imitate`"),
            ("NONE", "Stand still", "No controller: the humanoid holds its ready pose and does not strike"),
        ),
        default="SHIPPED",
    )
    controller_path: StringProperty(
        name="Bundle",
        description="The tracking bundle (.npz) this humanoid plays with",
        subtype="FILE_PATH",
    )
    rig: PointerProperty(
        name="Rig",
        description="Your armature to bake this humanoid onto; empty: the built-in character",
        type=bpy.types.Object,
        poll=_is_armature,
    )
    bone_map: EnumProperty(
        name="Bone map",
        description="How the simulation's bodies map onto the rig's bones",
        items=(
            ("MIXAMO", "Mixamo", "mixamorig:Hips, Spine, Neck, RightArm, ..."),
            (
                "RIGIFY",
                "Rigify (FK)",
                "torso, spine_fk.002, neck, upper_arm_fk.R, ... (the FK controls, never DEF- bones; limbs switched to FK)",
            ),
            (
                "MPFB",
                "MPFB (game engine)",
                "MPFB / MakeHuman game-engine skeleton: pelvis, spine_01, neck_01, upperarm_r, lowerarm_r, ...",
            ),
            ("CUSTOM", "Custom", "A JSON text block {body name: bone name}"),
        ),
        default="MIXAMO",
    )
    custom_map: PointerProperty(
        name="Map text",
        description="Text block holding a JSON object {body name: bone name} (bodies as in docs/bodies.md)",
        type=bpy.types.Text,
    )
    fit_rig: BoolProperty(
        name="Fit to rig",
        description=(
            "Stand the rig on the floor at its own leg length and reach its wrists and ankles to the simulated "
            "body's, so the paddle in its hand is where the body's was and planted feet stay put; off: the "
            "body's joint angles exactly (the rig's own proportions decide where its hands and feet go, and the "
            "paddle, carried by its hand either way, then meets the ball only if they match the body's)"
        ),
        default=True,
    )
    rest_facing: EnumProperty(
        name="Rig faces",
        description="The world direction the rig faces in its rest pose",
        items=[(k, k, f"The rig's rest pose faces {k}") for k in FACINGS],
        default="-Y",
    )
    strategy: EnumProperty(
        name="Strategy",
        description="How this player chooses its shots: a shot list, random, human-like (match statistics) or a "
        "learned policy (competitive: plays to win; cooperative: keeps the rally going)",
        items=STRATEGIES,
        default="shots",
    )
    limits: BoolProperty(
        name="Human limits",
        description="Floating paddle: react, step, reach and swing like a club player, so wide or fast balls "
        "can beat it (off: it returns every ball it can plan)",
        default=False,
    )
    temperature: FloatProperty(
        name="Temperature",
        description="Learned strategy: how freely it samples its choices (0: always its most typical shot)",
        default=1.0,
        min=0.0,
        max=3.0,
    )
    target_spread: FloatProperty(
        name="Target spread",
        description="Learned strategy: targets pushed toward the lines (above 1) or the middle (below 1)",
        default=1.0,
        min=0.0,
        max=2.0,
    )
    aggressiveness: FloatProperty(
        name="Aggressiveness",
        description="Learned strategy: of 8 sampled shots play the riskiest (near the lines, fast skills; 1) or "
        "the safest (-1); 0 plays the first",
        default=0.0,
        min=-1.0,
        max=1.0,
    )
    skill_weights: FloatVectorProperty(
        name="Skill weights",
        description="Learned strategy: how much it prefers each skill ("
        + ", ".join(label for _, label, _ in SKILLS)
        + "); 0 never plays it",
        size=len(SKILLS),
        default=(1.0,) * len(SKILLS),
        min=0.0,
        max=10.0,
    )
    normal_noise_rad: FloatProperty(
        name="Face wobble",
        description="Floating paddle: random tilt of the paddle face at each stroke (standard deviation); "
        "more makes more nets and outs",
        default=0.03,
        min=0.0,
        max=0.2,
        subtype="ANGLE",
        unit="ROTATION",
    )
    speed_noise: FloatProperty(
        name="Speed error",
        description="Floating paddle: random error of the racket speed at each stroke (standard deviation, "
        "as a fraction of the planned speed)",
        default=0.02,
        min=0.0,
        max=0.5,
        subtype="FACTOR",
    )


class TTS_Shot(bpy.types.PropertyGroup):
    """One directed shot: player, skill and landing target."""

    player: EnumProperty(
        name="Player",
        description="Who plays this shot",
        items=(
            ("ANY", "Whoever", "Whoever's turn it is"),
            ("0", "Player 0", "Player 0"),
            ("1", "Player 1", "Player 1"),
        ),
        default="ANY",
    )
    skill: EnumProperty(
        name="Skill", description="The stroke to play", items=SKILLS, default="forehand_drive"
    )
    target: FloatVectorProperty(
        name="Target",
        description="Landing point on the opponent's half (x along the table, y across), metres",
        size=2,
        default=(1.0, 0.3),
        unit="LENGTH",
    )
    speed: EnumProperty(
        name="Speed",
        description="How fast the shot flies: the stroke's own pace, or slow, medium or fast (a floating paddle "
        "plays a longer or shorter flight of the stroke's range; a whole-body humanoid swings slower or faster)",
        items=(
            ("NONE", "Own pace", "The stroke's own: a floating paddle's fastest flight that clears the net"),
            ("slow", "Slow", "A long, slow flight (a humanoid swings at 0.4-0.55 of the clip's pace)"),
            ("medium", "Medium", "A middle flight (a humanoid swings at 0.55-0.85 of the clip's pace)"),
            ("fast", "Fast", "The fastest flight that clears the net (a humanoid at 0.85-1 of the pace)"),
        ),
        default="NONE",
    )
    spin: EnumProperty(
        name="Spin",
        description="The spin the racket gives the ball: the stroke's own, topspin, backspin or sidespin (a floating "
        "paddle brushes it on; a humanoid on the whole-body controller turns its face to give it where a face "
        "that lands does, else plays without and says so)",
        items=(
            ("NONE", "Own spin", "Whatever the stroke's face and swing give"),
            ("top", "Topspin", "The racket brushes up the back of the ball: it dips and kicks forward"),
            ("back", "Backspin", "The racket brushes down under the ball: it floats and checks"),
            ("side", "Sidespin", "The racket brushes across the ball: it curves"),
        ),
        default="NONE",
    )
    hit: IntProperty(
        name="Hit",
        description="The rally's hit this shot is played at (2: the return of serve, 3: the server's next "
        "stroke...; the serve is 1); 0: the player's next stroke, in the list's order",
        default=0,
        min=0,
        max=200,
    )
    arc_m: FloatProperty(
        name="Arc",
        description="How high the ball passes the net: at least this much between the ball and the net's top "
        "(0: the planner's own 5 cm margin)",
        default=0.0,
        min=0.0,
        max=1.0,
        unit="LENGTH",
    )
    target_object: PointerProperty(
        name="Target empty",
        description="The empty marking the landing point; drag it on the table (its x, y are what is simulated)",
        type=bpy.types.Object,
        poll=_is_empty,
    )
    # What the last Simulate made of it (shots.record_results): one of sim_backend.match.shot_report's
    # statuses, or "not sent"; "" before any Simulate.
    result_status: StringProperty(
        name="Result status",
        description="How the last Simulate played this shot: as planned, another stroke, not on the far half, not played or not sent",
        default="",
    )
    result: StringProperty(name="Result", description="What the last Simulate made of this shot", default="")


class TTS_Settings(bpy.types.PropertyGroup):
    """Everything the Table Tennis panels edit (Scene.tabletennis)."""

    mode: EnumProperty(
        name="Mode",
        description="A competitive match to 11 or cooperative rallies",
        items=(
            ("match", "Match", "Competitive points with the ITTF rules"),
            ("rally", "Rally", "Cooperative rallies"),
        ),
        default="match",
    )
    points: IntProperty(
        name="Points", description="Points (match) or rallies (rally mode) to play", default=3, min=1, max=500
    )
    seed: IntProperty(name="Seed", description="Random seed of the simulation", default=0, min=0)
    rate_hz: FloatProperty(
        name="Rate",
        description="Recording rate, frames per second of simulated time",
        default=120.0,
        min=120.0,
        max=600.0,
    )
    first_server: IntProperty(
        name="First server", description="Which player serves first", default=0, min=0, max=1
    )
    serve_target: EnumProperty(
        name="Serve target",
        description="Where serves land on the receiver's court",
        items=(
            ("RANDOM", "Random", "Each serve lands at a random point 0.6-1.1 m from the net"),
            ("FIXED", "Fixed", "Every serve aims at the depth and side set below, from the receiver's view"),
        ),
        default="RANDOM",
    )
    serve_depth_m: FloatProperty(
        name="Depth",
        description="How far from the net serves land on the receiver's court",
        default=0.8,
        min=0.2,
        max=1.3,
        unit="LENGTH",
    )
    serve_y_m: FloatProperty(
        name="Side",
        description="How far to the receiver's left serves land (negative: to the receiver's right)",
        default=0.0,
        min=-0.7,
        max=0.7,
        unit="LENGTH",
    )
    toss_height_m: FloatProperty(
        name="Toss height",
        description="How high the server tosses the ball above the hand (the rules ask for at least 16 cm)",
        default=0.2936,
        min=0.16,
        max=1.0,
        unit="LENGTH",
    )
    player_0: PointerProperty(
        type=TTS_PlayerSettings, name="Player 0", description="The player at negative x"
    )
    player_1: PointerProperty(
        type=TTS_PlayerSettings, name="Player 1", description="The player at positive x"
    )
    shots: CollectionProperty(type=TTS_Shot, name="Shots", description="Directed shots, played in order")
    active_shot: IntProperty(
        name="Active shot", description="The shot selected in the list", default=0, min=0
    )
    recording_path: StringProperty(
        name="Recording",
        description="The recording (.npz) to bake; Simulate writes it here",
        default="//table_tennis.npz",
        subtype="FILE_PATH",
    )
    frame_start: IntProperty(
        name="Start frame", description="Frame at which the recording's first sample lands", default=1
    )
    set_frame_range: BoolProperty(
        name="Set frame range", description="Fit the scene's frame range to the bake", default=True
    )
    frame_rate: EnumProperty(
        name="Frame rate",
        description="Frames per second of the bake (the scene's frame rate is set to it)",
        items=FRAME_RATES,
        default="SCENE",
    )
    bake_players: BoolProperty(
        name="Players", description="Bake the humanoids onto their characters", default=True
    )
    bake_paddles: BoolProperty(name="Paddles", description="Bake the paddles", default=True)
    bake_ball: BoolProperty(name="Ball", description="Bake the ball, with its spin", default=True)
    bake_markers: BoolProperty(
        name="Markers", description="Timeline markers at serves, hits, bounces and points", default=True
    )
    bake_score: BoolProperty(name="Score", description="The animated score text above the net", default=True)
    bake_arena: BoolProperty(
        name="Arena",
        description="Make the add-on's floor, table and net again where they are missing from the scene "
        "(deleted, or never made), and say so; only the missing ones, nothing else is touched. Off: bake "
        "without them",
        default=True,
    )
    bake_after_simulate: BoolProperty(
        name="Bake when done",
        description="Bake the recording as soon as the simulation finishes",
        default=True,
    )
    camera_rig: EnumProperty(
        name="Camera",
        description="Camera rig to add",
        items=(
            (
                "FRAME_SIDE",
                "Broadcast side, framed",
                "From the side line, standing where both players, the ball in play and the table fill the frame; "
                "framed per point from the recording, a cut (30 degrees round) at each new point",
            ),
            (
                "FRAME_SERVER",
                "Behind the server, framed",
                "From behind the point's server (a camera at each end, cut markers switch between them), "
                "framed per point on both players, the ball in play and the table",
            ),
            (
                "FRAME_PLAYER",
                "Close on a player, framed",
                "From in front of and beside one player (Close on), framed per point on that player and the ball "
                "on its half",
            ),
            ("BROADCAST", "Broadcast", "High behind player 0, looking down the table"),
            ("SIDE", "Side line", "Level with the net, from the -y side"),
            ("BEHIND", "Behind player 0", "At eye height behind player 0, the player's view of the table"),
            ("FOLLOW", "Follow ball", "From the side, tracking the ball"),
            (
                "RALLY",
                "Broadcast, follows rally",
                "High on the side line, sliding along the table after the ball with damping (keyed from the recording)",
            ),
        ),
        default="FRAME_SIDE",
    )
    between_points: EnumProperty(
        name="Between points",
        description="What the bake does where the simulation puts the players back at their ready stance "
        "for the next point",
        items=(
            (
                "CUT",
                "Cut",
                "A strip per point and a cut to the next (framed cameras: a cut marker at each point's first frame)",
            ),
            (
                "GLIDE",
                "Glide back",
                "Each player glides back to its ready stance at a walking pace (1.2 m/s) in the dead time before "
                "the next point, its joints easing into the ready pose; the feet slide (no steps), the ball is "
                "as simulated",
            ),
        ),
        default="CUT",
    )
    camera_player: IntProperty(
        name="Close on",
        description="Which player the close framed camera keeps in frame",
        default=0,
        min=0,
        max=1,
    )
    ball_scale: FloatProperty(
        name="Ball size",
        description="How much larger than life the baked ball is drawn (1: true size); larger reads better in "
        "small renders but sinks into the table and the paddle at contacts",
        default=1.0,
        min=1.0,
        max=4.0,
    )
    ball_trail: BoolProperty(
        name="Ball trail",
        description="Six smaller balls following the ball on its path (1/120 s apart), so its flight reads in "
        "small renders; the trail starts again at each point",
        default=True,
    )
    use_addon_world: BoolProperty(
        name="Add-on's world",
        description="Create Arena gives the scene the add-on's lit world even when it has one of its own (yours "
        "stays in the file, kept by a fake user); off: only a scene without a world gets it",
        default=False,
    )
    render_rally: IntProperty(
        name="Rally", description="Which rally (point) Render Rally renders, 1 = the first", default=1, min=1
    )
    frame_hit: IntProperty(
        name="Hit",
        description="Which hit of the recording Frame Hit frames (0 = the first)",
        default=0,
        min=0,
    )
    render_engine: EnumProperty(
        name="Engine",
        description="Render engine (EEVEE needs a GPU to be fast; Workbench and Cycles run on the CPU)",
        items=(
            ("BLENDER_WORKBENCH", "Workbench", "Fast flat shading"),
            ("CYCLES", "Cycles", "Path tracing"),
            ("BLENDER_EEVEE", "EEVEE", "Real-time engine (slow without a GPU)"),
        ),
        default="BLENDER_WORKBENCH",
    )
    render_format: EnumProperty(
        name="Format",
        description="What Render Animation writes",
        items=(
            ("PNG", "PNG frames", "One PNG file per frame"),
            ("FFMPEG", "Video", "One MPEG-4 (H.264) video"),
        ),
        default="PNG",
    )
    render_samples: IntProperty(
        name="Samples", description="Cycles samples per pixel", default=16, min=1, max=4096
    )
    render_path: StringProperty(
        name="Output", description="Where renders are written", default="//render/", subtype="FILE_PATH"
    )
    # Progress of a running simulation (shown in the panel).
    progress: FloatProperty(
        name="Progress",
        description="Progress of the running simulation",
        default=0.0,
        min=0.0,
        max=1.0,
        subtype="FACTOR",
    )
    status: StringProperty(name="Status", description="What the add-on did last", default="")


CLASSES = (TTS_PlayerSettings, TTS_Shot, TTS_Settings)


def shot_target_xy(shot: TTS_Shot) -> tuple[float, float]:
    """Where a shot should land: its empty's x, y (world) when it has one, else the stored target."""
    obj = shot.target_object
    if obj is None:
        return float(shot.target[0]), float(shot.target[1])
    where = obj.matrix_world.translation if obj.parent is not None else obj.location
    return float(where[0]), float(where[1])


def _sent_shots(settings: TTS_Settings) -> list[TTS_Shot]:
    """The shots the simulation plays: a player's own with the shot-list strategy, "whoever" ones when both use it."""
    uses = [p.strategy == "shots" for p in (settings.player_0, settings.player_1)]
    return [s for s in settings.shots if (all(uses) if s.player == "ANY" else uses[int(s.player)])]


def player_controller(index: int, player) -> str:
    """The PlayerSpec.controller string of a player: '' (shipped), 'wbc', 'none', or an existing bundle's path."""
    if player.kind != "humanoid" or player.controller == "SHIPPED":
        return ""
    if player.controller == "NONE":
        return "none"
    if player.controller == "WBC":
        return "wbc"
    path = bpy.path.abspath(player.controller_path) if player.controller_path else ""
    if not path or not os.path.isfile(path):
        raise ValueError(f"player {index}: controller bundle {player.controller_path!r} is not a file")
    return path


def settings_request(settings: TTS_Settings) -> dict:
    """The plain dict the simulation worker turns into MatchSettings (shot targets read off their empties)."""
    return {
        "mode": settings.mode,
        "points": settings.points,
        "seed": settings.seed,
        "rate_hz": settings.rate_hz,
        "first_server": settings.first_server,
        "serve_depth_m": round(settings.serve_depth_m, 4) if settings.serve_target == "FIXED" else None,
        "serve_y_m": round(settings.serve_y_m, 4) if settings.serve_target == "FIXED" else None,
        "toss_height_m": round(settings.toss_height_m, 4),
        "players": [
            {
                "kind": p.kind,
                "handedness": p.handedness,
                "height_m": round(p.height_m, 4),
                "normal_noise_rad": round(p.normal_noise_rad, 6),
                "speed_noise": round(p.speed_noise, 6),
                "controller": player_controller(i, p),
                "strategy": p.strategy,
                "limits": "human" if p.limits else "none",
                "temperature": round(p.temperature, 6),
                "target_spread": round(p.target_spread, 6),
                "aggressiveness": round(p.aggressiveness, 6),
                "skill_weights": [round(w, 6) for w in p.skill_weights],
            }
            for i, p in enumerate((settings.player_0, settings.player_1))
        ],
        "shots": [
            {
                "skill": s.skill,
                "speed": "" if s.speed == "NONE" else s.speed,
                "arc_m": round(s.arc_m, 4),
                "hit": s.hit or None,
                "spin": "" if s.spin == "NONE" else s.spin,
                "target": list(shot_target_xy(s)),
                "player": None if s.player == "ANY" else int(s.player),
            }
            for s in _sent_shots(settings)
        ],
    }


def register_properties() -> None:
    bpy.types.Scene.tabletennis = PointerProperty(
        type=TTS_Settings, name="Table Tennis", description="Table Tennis Sim settings"
    )


def unregister_properties() -> None:
    del bpy.types.Scene.tabletennis
