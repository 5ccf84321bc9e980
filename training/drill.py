"""The skill level's drill: launched balls played one at a time by a skill controller, until one is not
returned. It is the evaluation's loop (training.evaluation) and the bandit learners' (training.ball_control,
training.mixer: one decision per ball).

One episode: the humanoid starts in its ready stance; a ball is launched at it (sim_backend.ballistics.launcher,
from the training or the hard distribution) with a skill command and a landing target on the far
half; the humanoid's controller plays a stroke. A good return touches the paddle and then lands on
the far half; then the next ball comes (the body keeps its state). The first ball not returned
well ends the episode; "Avg hits" is the mean count of good returns per episode, capped at
`max_hits`. Each stroke is recorded (`StrokeRecord`): the learners' rewards and the evaluation's
style and skill metrics are computed from it.

The loop is the same as a match's (sim_backend.match.loop): the 1.2 kHz ball world with the paddle taken
from the hand at every 240 Hz body step, and the controller's PD targets at 30 Hz.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sim_backend.ballistics.flight import BallState
from sim_backend.ballistics.launcher import BallLauncher, LaunchSpec
from sim_backend.players.humanoid import BodyGroup
from sim_backend.skill.catalog import SKILLS
from sim_backend.world import quat
from sim_backend.world.ball_world import SURFACE_FLOOR, SURFACE_TABLE, BallWorld
from sim_backend.world.dimensions import TABLE
from sim_backend.world.humanoid import PlayerConfig
from sim_backend.world.physics import BallPhysics

FALL_HEIGHT_M = 0.55
MAX_BALL_S = 3.0


@dataclass
class StrokeRecord:
    """One ball: the command, what happened, and the body around the paddle contact (for the metrics)."""

    skill: str
    target_xy: tuple[float, float]
    planned: bool
    hit: bool = False
    good: bool = False
    landing_xy: tuple[float, float] | None = None
    # At the paddle contact: pelvis qpos (7) and the paddle's position, quaternion and velocity.
    contact_root: np.ndarray | None = None
    contact_paddle: tuple | None = None
    # Joint angles (31) at 30 Hz from 0.4 s before the contact to 0.2 s after (None without a hit).
    window: np.ndarray | None = None
    outcome: str = ""
    # The closest the paddle centre came to the ball centre before the contact (the paddle reward's input).
    closest_m: float = math.inf
    fell: bool = False
    # At the paddle contact, from the ball world's contact: the ball (velocity and spin before it), the
    # contact normal (world, toward the ball), the racket velocity, and the ball centre in the paddle
    # frame (origin the blade centre, z out of the forehand face; see `ball_on_blade`).
    contact_ball: BallState | None = None
    contact_normal: np.ndarray | None = None
    contact_racket_vel: np.ndarray | None = None
    contact_blade: np.ndarray | None = None

    @property
    def landing_error_m(self) -> float:
        if self.landing_xy is None:
            return math.nan
        return math.hypot(self.landing_xy[0] - self.target_xy[0], self.landing_xy[1] - self.target_xy[1])


@dataclass
class DrillResult:
    episodes: list[list[StrokeRecord]] = field(default_factory=list)

    @property
    def strokes(self) -> list[StrokeRecord]:
        return [s for ep in self.episodes for s in ep]

    def hits_per_episode(self) -> list[int]:
        return [sum(s.good for s in ep) for ep in self.episodes]


def run_drill(
    config: PlayerConfig,
    make_controller: Callable[[BodyGroup, BallPhysics], object],
    n_balls: int,
    launch: LaunchSpec = LaunchSpec(),
    seed: int = 0,
    max_hits: int = 20,
    physics: BallPhysics = BallPhysics(),
    target_depth_m: tuple[float, float] = (0.4, 1.15),
    target_y_m: tuple[float, float] = (-0.55, 0.55),
    skills: tuple[str, ...] = SKILLS,
    progress: Callable[[int], None] | None = None,
    motors: bool = False,
) -> DrillResult:
    """Launch `n_balls` balls in episodes (see the module docstring) and return what happened to each.

    `motors`: the body on torque motors (for the whole-body controller) instead of PD actuators."""
    rng = np.random.default_rng(seed)
    launcher = BallLauncher(0, launch, physics)
    group = BodyGroup([config], [0], motors=[motors])
    controller = make_controller(group, physics)
    world = BallWorld(1, n_paddles=1, physics=physics)
    body_dt = group.dt_s
    substeps = round(body_dt / physics.timestep_s)
    p = group.world.players[0]
    result = DrillResult()
    balls = 0
    t = 0.0
    while balls < n_balls:
        group.reset()
        controller.reset(t, group.data)
        episode: list[StrokeRecord] = []
        result.episodes.append(episode)
        # Settle in the ready stance before the first ball.
        t = _run(world, group, controller, t, 0.3, substeps)
        while balls < n_balls:
            shot = launcher.sample(rng)
            skill = skills[int(rng.integers(len(skills)))]
            target = (
                float(rng.uniform(*target_depth_m)),
                float(rng.uniform(*target_y_m)),
            )
            world.set_ball([0], shot.pos, shot.vel, np.array([shot.spin]))
            ball = BallState(t, shot.pos, shot.vel, shot.spin)
            rec = StrokeRecord(skill, target, controller.plan(ball, False, target, skill, t))
            balls += 1
            if progress is not None:
                progress(balls)
            t = _play_ball(world, group, controller, rec, t, substeps, p)
            episode.append(rec)
            if not rec.good or sum(s.good for s in episode) >= max_hits:
                break
    return result


def ball_on_blade(ball_pos, paddle, dt_s: float) -> np.ndarray:
    """The ball centre in the paddle frame (origin the blade centre, z the forehand normal, x toward the
    tip) `dt_s` after the paddle had the pose and velocity `paddle` (a PaddleCommand): the ball world
    moves the paddle at that velocity through its substeps."""
    vel, w = np.asarray(paddle.vel, float), np.asarray(paddle.angvel, float)
    pos = np.asarray(paddle.pos, float) + vel * dt_s
    q = tuple(paddle.quat)
    turn = float(np.linalg.norm(w)) * dt_s
    if turn > 1e-12:
        q = quat.mul(quat.from_axis_angle(tuple(w / np.linalg.norm(w)), turn), q)
    return np.asarray(quat.rotate(quat.conj(q), tuple(np.asarray(ball_pos, float) - pos)))


def _step(world: BallWorld, group: BodyGroup, controller, t: float, substeps: int):
    """One body step; returns the world time after it, the ball's contacts and the paddle command the
    ball world moved the paddle from."""
    c = group.paddle(0)
    world.set_paddle_one(0, 0, c.pos, c.quat, c.vel, c.angvel)
    contacts = world.advance(substeps)
    controller.act(t, group.data, c)
    group.step()
    return float(world.time[0]), contacts, c


def _park(world: BallWorld) -> None:
    """The ball out of play, beside the table."""
    world.set_ball([0], (0.0, 3.0, 0.5), (0.0, 0.0, 0.0))


def _sample(history: list, t: float, next_sample: float, group: BodyGroup, p) -> float:
    """Append the joint angles at 30 Hz (the metrics' window); returns the next sampling time."""
    if t >= next_sample:
        history.append((t, group.data.qpos[p.joint_qpos].copy()))
        next_sample += 1.0 / 30.0
    return next_sample


def _run(world, group, controller, t: float, duration_s: float, substeps: int) -> float:
    """Step with the ball parked out of play."""
    end = t + duration_s
    while t < end - 1e-9:
        _park(world)
        t, _, _ = _step(world, group, controller, t, substeps)
    return t


def _play_ball(world, group, controller, rec: StrokeRecord, t: float, substeps: int, p) -> float:
    """Step until this ball's fate is known; fill `rec`."""
    start = t
    own_bounces = 0
    history: list[tuple[float, np.ndarray]] = []
    next_sample = t
    contact_t = None
    while True:
        t_sent = t
        t, contacts, sent = _step(world, group, controller, t, substeps)
        next_sample = _sample(history, t, next_sample, group, p)
        if not rec.hit:
            rec.closest_m = min(
                rec.closest_m, float(np.linalg.norm(np.asarray(group.paddle(0).pos) - world.ball_pos[0]))
            )
        if group.diverged or not np.all(np.isfinite(group.data.qpos)):
            rec.outcome = "diverged"
            return t
        if group.data.qpos[p.root_qpos.start + 2] < FALL_HEIGHT_M:
            rec.outcome = "fell"
            rec.fell = True
            return t
        for i in range(len(contacts.env)):
            surface, pos = int(contacts.surface[i]), contacts.pos[i]
            if surface >= 3 and not rec.hit:
                rec.hit = True
                contact_t = float(contacts.t_s[i])
                rec.contact_root = group.data.qpos[p.root_qpos].copy()
                c = group.paddle(0)
                rec.contact_paddle = (np.array(c.pos), np.array(c.quat), np.array(c.vel))
                rec.contact_ball = BallState(
                    contact_t, tuple(contacts.pos[i]), tuple(contacts.vel_in[i]), tuple(contacts.spin_in[i])
                )
                rec.contact_normal = contacts.normal[i].copy()
                rec.contact_racket_vel = np.array(sent.vel, float)
                rec.contact_blade = ball_on_blade(contacts.pos[i], sent, contact_t - t_sent)
            elif surface == SURFACE_TABLE and not rec.hit:
                own_bounces += 1
                if pos[0] > 0 or own_bounces > 1:
                    rec.outcome = "missed"
                    return t
            elif surface == SURFACE_TABLE and rec.hit:
                rec.landing_xy = (float(pos[0]), float(pos[1]))
                rec.good = pos[0] > 0 and abs(pos[0]) <= TABLE.half_length_m
                rec.outcome = "returned" if rec.good else "landed on own court"
                return _finish_window(rec, history, contact_t, world, group, controller, t, substeps, p)
            elif surface == SURFACE_FLOOR or (surface != SURFACE_TABLE and surface < 3):
                rec.outcome = "net" if surface != SURFACE_FLOOR else ("out" if rec.hit else "missed")
                if rec.hit:
                    return _finish_window(rec, history, contact_t, world, group, controller, t, substeps, p)
                return t
        if t - start > MAX_BALL_S:
            rec.outcome = "timeout"
            return t


def _finish_window(rec, history, contact_t, world, group, controller, t, substeps, p) -> float:
    """Record the joint angles from 0.4 s before the contact to 0.2 s after (stepping on if needed)."""
    next_sample = history[-1][0] + 1.0 / 30.0 if history else t
    while t < contact_t + 0.2:
        _park(world)
        t, _, _ = _step(world, group, controller, t, substeps)
        next_sample = _sample(history, t, next_sample, group, p)
    times = np.array([h[0] for h in history])
    frames = np.stack([h[1] for h in history])
    want = contact_t + np.arange(-12, 7) / 30.0
    idx = np.clip(np.searchsorted(times, want), 0, len(times) - 1)
    rec.window = frames[idx]
    return t
