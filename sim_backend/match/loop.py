"""Simulate a rally or a match between two players and return its Recording: `simulate(settings)`.

The one call the Blender add-on and the CLI make. Each frame (1 / rate_hz) the players write their
paddles into the ball world, which steps its substeps in C; the referee judges the contacts; players
plan their next stroke when the ball comes their way (and re-plan once it has bounced on their side).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim_backend.ballistics.flight import Aero, BallState, predict
from sim_backend.ballistics.planner import RacketPlanner, side_sign
from sim_backend.io.recording import Recording, make_meta
from sim_backend.match.referee import Referee, diverged, out_of_area
from sim_backend.match.rules import MatchScore
from sim_backend.players.person import PersonRuntime
from sim_backend.players.runtime import PlayerRuntime, make_players
from sim_backend.settings import MatchSettings
from sim_backend.skill.catalog import SKILL_STYLES
from sim_backend.strategy.base import MatchContext, Shot, ShotListQueue, Situation, Strategy
from sim_backend.strategy.decisions import Recorder, to_meta
from sim_backend.strategy.observation import observe
from sim_backend.strategy.registry import build_strategy
from sim_backend.world import quat
from sim_backend.world.ball_world import BallWorld
from sim_backend.world.body_world import FALL_PELVIS_Z_M
from sim_backend.world.dimensions import GRAVITY_MPS2, TABLE

Progress = Callable[[float, str], None]
# What `simulate` shows a watcher at each recorded frame: t, the ball's position and quaternion, the
# paddles' positions and quaternions, and each player's body poses (positions (B, 3), quaternions (B, 4)).
Watch = Callable[[float, dict], None]

TOSS_HOLD_S = 0.4


class Cancelled(Exception):
    """The caller asked the simulation to stop (progress callback returned True)."""


@dataclass
class _Frames:
    """Per-frame arrays collected while simulating."""

    time: list
    ball_pos: list
    ball_vel: list
    ball_quat: list
    ball_spin: list
    paddle_pos: list
    paddle_quat: list
    paddle_vel: list
    body_pos: list
    body_quat: list
    qpos: list


class Strategies:
    """Each player's strategy (`PlayerSpec.strategy`), asked for a shot when the ball starts toward it;
    the shot list's queue is shared by both players."""

    def __init__(
        self,
        settings: MatchSettings,
        rng: np.random.Generator,
        runtimes: list[PlayerRuntime] | None = None,
        overrides: dict[int, Strategy] | None = None,
        record: tuple[int, ...] = (),
    ) -> None:
        context = MatchContext(ShotListQueue(settings.shots), rng)
        self.shots = context.shots
        self.players = settings.players
        self.runtimes = runtimes
        self.cooperative = settings.mode == "rally"
        overrides = overrides or {}
        self.by_player = [
            overrides[i] if i in overrides else build_strategy(spec.strategy, i, context, spec.style())
            for i, spec in enumerate(settings.players)
        ]
        # The strategies asked for serve targets: the players' own even where a recorder wraps them (`record`:
        # the players whose decisions are kept, sim_backend.strategy.decisions).
        self.servers = list(self.by_player)
        self.recorders = {i: Recorder(self.by_player[i]) for i in record}
        for i, recorder in self.recorders.items():
            self.by_player[i] = recorder

    def next(self, player: int, ball: BallState | None = None, hit: int | None = None) -> Shot:
        """The shot `player` plays at `ball` (the ball as it comes, for choosing a skill by its side) as the
        rally's hit number `hit`."""
        spec = self.players[player]
        t = ball.t_s if ball is not None else 0.0
        obs = None
        if self.runtimes is not None:
            obs = observe(player, self.runtimes[player].state(t), self.runtimes[1 - player].state(t), ball)
        situation = Situation(player, ball, spec.kind, spec.handedness, self.cooperative, obs, hit)
        return self.by_player[player].next_shot(situation)

    def played(self, player: int) -> None:
        """`player` struck the ball: the shot handed to it is used up."""
        self.by_player[player].played()

    def new_point(self) -> None:
        """A new point: listed shots handed out but never struck (the ball did not come back) go back in line."""
        self.shots.new_point()
        for strategy in self.by_player:
            strategy.new_point()


def hit_detail(player, shot: Shot, place: int | None) -> dict:
    """What a hit event adds about its shot: the shot list's place (None: not from the list), the skill the
    player played (a player that does not say plays the one asked for) and, where it is another, why; where
    the shot's spin was not aimed for, why."""
    played, why = player.played_skill() if hasattr(player, "played_skill") else (shot.skill, None)
    out: dict = {"shot": place, "played": played or shot.skill}
    if why:
        out["why"] = why
    missed = player.missed_spin() if shot.spin and hasattr(player, "missed_spin") else None
    if missed:
        out["spin_missed"] = missed  # the shot's spin was not aimed for, and why
    return out


def _serve_target(rng: np.random.Generator, server: int, settings: MatchSettings) -> tuple[float, float]:
    """Where a serve should land: the settings' point in the receiver's view, or a random one."""
    sign = -side_sign(server)  # the receiver's half
    depth = rng.uniform(0.6, 1.1) if settings.serve_depth_m is None else settings.serve_depth_m
    if settings.serve_y_m is None:
        return (sign * depth, rng.uniform(-0.45, 0.45))
    # The receiver at -x faces +x, its left is +y; the receiver at +x faces -x, its left is -y.
    return (sign * depth, settings.serve_y_m if sign < 0 else -settings.serve_y_m)


def simulate(
    settings: MatchSettings,
    progress: Progress | None = None,
    strategies: dict[int, Strategy] | None = None,
    frames: bool = True,
    watch: Watch | None = None,
    stop: Callable[[], bool] | None = None,
    tracks: dict[int, object] | None = None,
    record_decisions: bool = False,
) -> Recording:
    """Play `settings.points` points (or until the match is won) and return the recording.

    `strategies`: strategy objects that replace the named ones of these players (training collects
    demonstrations through them). `frames` False: a recording of the first and last frames only, with
    all the events (training plays many points and reads only how they went). Live play
    (sim_backend.match.live): `watch` sees every recorded frame as it is made; `stop` is asked after every
    step and, once it says True, the point in play is voided ("ended") and the recording returned;
    `tracks` gives person players their pose sources (a `PoseTrack` or live poses) instead of their files;
    `record_decisions` (always, when a person plays) keeps the choosing players' decisions in the recording's
    meta ("decisions": player -> sim_backend.strategy.decisions rows), for learning from the play."""
    settings.validate()
    rng = np.random.default_rng(settings.seed)
    physics = settings.physics
    frame_dt = 1.0 / settings.rate_hz
    substeps = max(1, round(frame_dt / physics.timestep_s))
    frame_dt = substeps * physics.timestep_s
    world = BallWorld(1, n_paddles=2, physics=physics)
    planner = RacketPlanner(physics)
    aero = Aero.from_physics(physics)
    players, bodies = make_players(settings.players, planner, rng, tracks)
    infos = [p.info() for p in players] if watch is not None else []
    # A person's paddle is given the velocity to its next pose at each write: every frame, or every body step.
    write_s = (
        frame_dt if bodies is None else substeps // max(1, round(frame_dt / bodies.dt_s)) * physics.timestep_s
    )
    for p in players:
        if isinstance(p, PersonRuntime):
            p.attach(world, write_s)
    # Who chooses shots: everyone but a person (who plays as they play).
    chooses = [spec.kind != "person" for spec in settings.players]
    # Rally mode plays `points` rallies whatever the score: a best-of that nobody can win in that many points
    # (with n_games the match ended at 11 points and cut a 200-rally run to at most ~21 rallies).
    n_games = settings.n_games if settings.mode == "match" else 2 * settings.points + 1
    referee = Referee(physics, MatchScore(settings.first_server, n_games))
    # Play against a person keeps the agent's decisions: recorded person play can fine-tune it (training).
    keep = record_decisions or any(spec.kind == "person" for spec in settings.players)
    record = tuple(i for i in range(len(players)) if chooses[i]) if keep else ()
    picker = Strategies(settings, rng, players, strategies, record)
    keep_frames = frames
    frames = _Frames(*[[] for _ in range(11)])
    current_shot: dict[int, Shot] = {}
    points_done = 0
    t = 0.0
    holding = False

    def record(t_frame: float, qpos: np.ndarray, qvel: np.ndarray, last: bool = False) -> None:
        if not (keep_frames or last or not frames.time):
            return
        frames.time.append(t_frame)
        if frames.ball_pos and not math.isfinite(float(qpos[0:7].sum() + qvel[0:6].sum())):
            # The ball world diverged inside a block of substeps (the point is voided when the block ends):
            # show the ball where it last was finite rather than write NaN into the recording.
            for track in (frames.ball_pos, frames.ball_vel, frames.ball_quat, frames.ball_spin):
                track.append(track[-1])
        else:
            frames.ball_pos.append(qpos[0:3].copy())
            frames.ball_vel.append(qvel[0:3].copy())
            frames.ball_quat.append(qpos[3:7].copy())
            frames.ball_spin.append(quat.rotate(tuple(qpos[3:7]), tuple(qvel[3:6])))
        pos, rot, vel, bpos, bquat, joints = [], [], [], [], [], []
        for p in players:
            c = p.paddle(t_frame)
            pos.append(c.pos)
            rot.append(c.quat)
            vel.append(c.vel)
            bp, bq = p.body_poses()
            bpos.append(bp)
            bquat.append(bq)
            joints.append(p.qpos())
        frames.paddle_pos.append(pos)
        frames.paddle_quat.append(rot)
        frames.paddle_vel.append(vel)
        frames.body_pos.append(bpos)
        frames.body_quat.append(bquat)
        frames.qpos.append(joints)
        if watch is not None:
            watch(t_frame, {"ball_pos": frames.ball_pos[-1], "ball_quat": frames.ball_quat[-1],
                            "paddle_pos": pos, "paddle_quat": rot, "body_pos": bpos, "body_quat": bquat,
                            "score": referee.score, "players": infos})  # fmt: skip

    def plan_for(receiver: int, ball: BallState, bounced: bool) -> None:
        if not chooses[receiver]:
            return
        # The hit this stroke will be: one more than the point's hits so far (the serve's included).
        hit = 1 + sum(e["kind"] == "hit" for e in referee.events[point_events[0] :])
        shot = current_shot.get(receiver) or picker.next(receiver, ball, hit)
        current_shot[receiver] = shot
        style = SKILL_STYLES[shot.skill]
        players[receiver].plan_return(
            ball,
            shot.target_xy,
            bounced,
            shot.flight_time_range(style.flight_time_range_s),
            style.max_ball_speed_mps,
            None,
            skill=shot.skill,
            speed=shot.speed,
            arc_m=shot.arc_m,
            spin=shot.spin,
        )

    def step_frame() -> None:
        """Record the current frame and simulate on: one frame, or several while no paddle needs writing."""
        nonlocal t
        record(t, world.qpos[0], world.qvel[0])
        if bodies is not None:
            # Humanoid hands move the paddles: write them at every body step.
            body_steps = max(1, round(frame_dt / bodies.dt_s))
            for _ in range(body_steps):
                for k, p in enumerate(players):
                    c = p.paddle(t)
                    world.set_paddle_one(k, 0, c.pos, c.quat, c.vel, c.angvel)
                contacts = world.advance(substeps // body_steps)
                for p in players:
                    p.control(t)
                bodies.step()
                t = float(world.time[0])
                handle(contacts)
            return
        n_frames = 1 if holding else min(p.frames_ahead(t) for p in players)
        for k, p in enumerate(players):
            c = p.paddle(t)
            world.set_paddle_one(k, 0, c.pos, c.quat, c.vel, c.angvel)
        contacts = world.advance(substeps * n_frames)
        for i in range(1, n_frames):
            j = i * substeps - 1
            record(t + i * frame_dt, world.substep_qpos[0, j], world.substep_qvel[0, j])
        t = float(world.time[0])
        handle(contacts)

    def handle(contacts) -> None:
        if holding:
            return  # the ball rests in the server's hand: nothing it touches counts
        for i in range(len(contacts.env)):
            surface = int(contacts.surface[i])
            hitter = surface - 3 if surface >= 3 else None
            shot = current_shot.pop(hitter, None) if hitter is not None else None
            detail = None
            if hitter is not None and shot is not None:
                detail = hit_detail(players[hitter], shot, picker.shots.handed(hitter))
            if hitter is not None and chooses[hitter]:
                picker.played(hitter)
            outcome = referee.contact(
                surface,
                float(contacts.t_s[i]),
                contacts.pos[i],
                contacts.vel_in[i],
                contacts.vel_out[i],
                contacts.spin_in[i],
                target=shot.target_xy if shot else None,
                skill=shot.skill if shot else None,
                detail=detail,
            )
            after = BallState(
                float(contacts.t_s[i]),
                tuple(contacts.pos[i]),
                tuple(contacts.vel_out[i]),
                tuple(contacts.spin_out[i]),
            )
            if not referee.in_play or outcome is not None:
                continue
            if hitter is not None:
                plan_for(1 - hitter, after, bounced=False)
            elif surface == 0:
                side = 0 if contacts.pos[i][0] < 0 else 1
                if players[side].can_replan(after.t_s) and side in current_shot:
                    plan_for(side, after, bounced=True)
        if referee.in_play and bodies is not None and bodies.diverged:
            referee.void("diverged: a humanoid's state is not finite", t)
            bodies.reset()
        if referee.in_play and bodies is not None and (fallen := bodies.fallen()):
            # A point is decided by play, never by a fall: void it; the next point starts from the ready stance.
            referee.void(f"fall: player {fallen[0]}'s pelvis is below {FALL_PELVIS_Z_M} m", t)
        if referee.in_play:
            pos, vel = world.ball_pos, world.ball_vel
            if diverged(pos, vel)[0]:
                referee.void(f"diverged: ball position {pos[0].tolist()} velocity {vel[0].tolist()}", t)
                world.set_ball([0], (0.0, 0.0, TABLE.surface_z_m + 0.5), (0.0, 0.0, 0.0))
            elif out_of_area(pos)[0]:
                referee.left_play(t, pos[0])

    stopped = False
    point_events = [0]  # where the point in play's events start in the referee's

    def ended() -> bool:
        """Whether the caller has stopped the match (the point in play is then voided)."""
        nonlocal stopped
        if not stopped and stop is not None and stop():
            stopped = True
            referee.void("ended: the match was stopped", t)
        return stopped

    total_points = settings.points
    while points_done < total_points and not referee.score.match_over:
        server = referee.score.server
        for p in players:
            p.reset()
        if bodies is not None:
            bodies.reset()
        current_shot.clear()
        picker.new_point()
        sign = side_sign(server)
        toss_pos = np.array(
            [sign * (TABLE.half_length_m + 0.12), rng.uniform(-0.35, 0.35), TABLE.surface_z_m + 0.14]
        )
        chosen = players[server].toss_point(t, settings.toss_height_m)
        if chosen is not None:
            # The server tosses where the serve stroke it will play meets the ball.
            toss_pos = np.array(chosen, float)
        elif settings.players[server].kind == "humanoid":
            # Toss from the free hand's side, clear of the paddle held in front of the body.
            paddle_y = players[server].paddle(t).pos[1]
            if abs(toss_pos[1] - paddle_y) < 0.3:
                toss_pos[1] = paddle_y + (0.3 if paddle_y <= 0 else -0.3)
        hold_until = t + TOSS_HOLD_S
        holding = True
        while t < hold_until - 1e-9:
            world.set_ball([0], toss_pos, (0, 0, 0))
            step_frame()
            if ended():
                break
        holding = False
        if stopped:  # while the ball was in the server's hand
            break
        world.set_ball([0], toss_pos, (0, 0, 0))
        toss_speed = math.sqrt(2.0 * GRAVITY_MPS2 * settings.toss_height_m)
        world.set_ball([0], toss_pos, (0, 0, toss_speed))
        point_events[0] = len(referee.events)
        referee.serve(t)
        _plan_serve(
            players[server],
            server,
            BallState(t, tuple(toss_pos), (0.0, 0.0, toss_speed), (0, 0, 0)),
            rng,
            aero,
            settings,
            getattr(picker.servers[server], "serve_target", None),
        )
        start = t
        while referee.in_play:
            step_frame()
            if ended():
                break
            if t - start > settings.max_rally_s:
                referee.void(f"rally longer than max_rally_s = {settings.max_rally_s} s", t)
            if progress is not None and progress(
                (points_done + 0.5) / total_points, f"point {points_done + 1}"
            ):
                raise Cancelled()
        outcome = referee.outcome
        if outcome is not None and outcome.kind == "point":
            points_done += 1
        elif outcome is not None and outcome.kind in ("let", "void"):
            # A replayed point still costs time: cap the replays so a degenerate setup can't loop forever.
            points_done += 0.25
        if stopped:
            break
        end = t + settings.between_points_s
        while t < end - 1e-9:
            step_frame()
            if ended():
                break
        if progress is not None and progress(
            min(points_done / total_points, 1.0), f"point {math.ceil(points_done)}"
        ):
            raise Cancelled()
    record(t, world.qpos[0], world.qvel[0], last=True)
    rec = _recording(frames, players, referee, settings, 1.0 / frame_dt)
    if picker.recorders:
        rec.meta["decisions"] = {str(i): to_meta(r.decisions) for i, r in picker.recorders.items()}
    return rec


def _plan_serve(
    player: PlayerRuntime,
    server: int,
    toss: BallState,
    rng: np.random.Generator,
    aero: Aero,
    settings: MatchSettings,
    strategy_target: Callable[[int], tuple[float, float]] | None = None,
) -> None:
    """Strike the tossed ball on its way down, about 16 cm above where it was released; aimed where the
    settings say, else where the server's strategy serves (when it chooses serves), else at random."""
    flight = predict(toss, player.physics, duration_s=1.0, max_bounces=0, aero=aero)
    strike = next((s for s in flight.states if s.vel[2] < 0 and s.pos[2] <= toss.pos[2] + 0.16), None)
    if strike is not None:
        fixed = settings.serve_depth_m is not None or settings.serve_y_m is not None
        target = strategy_target(server) if strategy_target is not None and not fixed else None
        player.plan_serve(strike, target or _serve_target(rng, server, settings))


def _recording(
    frames: _Frames, players: list[PlayerRuntime], referee: Referee, settings: MatchSettings, rate_hz: float
) -> Recording:
    n_frames = len(frames.time)
    n_bodies = max(len(p.info().body_names) for p in players)
    body_pos = np.zeros((len(players), n_frames, n_bodies, 3))
    body_quat = np.zeros((len(players), n_frames, n_bodies, 4))
    body_quat[..., 0] = 1.0  # padding rows of players with fewer bodies: identity
    for k, p in enumerate(players):
        b = len(p.info().body_names)
        if b:
            body_pos[k, :, :b] = np.asarray([f[k] for f in frames.body_pos])
            body_quat[k, :, :b] = np.asarray([f[k] for f in frames.body_quat])
    meta = make_meta(rate_hz, [p.info() for p in players], seed=settings.seed, settings=settings.to_dict())
    return Recording(
        time=np.asarray(frames.time),
        ball_pos=np.asarray(frames.ball_pos),
        ball_vel=np.asarray(frames.ball_vel),
        ball_quat=np.asarray(frames.ball_quat),
        ball_spin=np.asarray(frames.ball_spin),
        paddle_pos=np.asarray(frames.paddle_pos).transpose(1, 0, 2),
        paddle_quat=np.asarray(frames.paddle_quat).transpose(1, 0, 2),
        paddle_vel=np.asarray(frames.paddle_vel).transpose(1, 0, 2),
        body_pos=body_pos,
        body_quat=body_quat,
        qpos=[np.asarray([f[k] for f in frames.qpos]).reshape(n_frames, -1) for k in range(len(players))],
        events=referee.events,
        meta=meta,
    )
