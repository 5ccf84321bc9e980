"""What the whole-body player's body follows: a stroke clip (or the ready stance) placed on the floor, and
the blend that carries the body from one into the next."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim_backend.skill.ball_control import StrokeChoice
from sim_backend.wbc.aim import turn_between
from sim_backend.wbc.track import ClipTrack, TrackSample, blend_sample
from sim_backend.world.dimensions import BALL, PADDLE


@dataclass
class Segment:
    """What the body follows: a clip placed on the floor, from `t0_s` (clip time 0)."""

    track: ClipTrack
    t0_s: float
    yaw: float
    shift: np.ndarray
    com_offset: np.ndarray  # where the feet are against where the clip has them (x, y, 0)
    hold: bool = False  # the ready stance: the clip's first frame, held
    choice: StrokeChoice | None = None
    t_contact_s: float = math.nan
    paddle_shift: np.ndarray = field(default_factory=lambda: np.zeros(3))  # window goal minus clip paddle
    face_turn: np.ndarray = field(default_factory=lambda: np.eye(3))
    aim_miss_m: float = 0.0  # the aimed face's predicted landing miss
    swing_scale: float = 1.0  # the window's paddle path about the contact point (< 1: a block)
    at_contact: TrackSample | None = None  # the clip at the contact
    n_steps: int = 0
    clip_feet: np.ndarray | None = None  # the clip's soles at its first frame, placed
    slow_from_s: float = math.inf
    slow: float = 1.0
    logged: bool = False
    target_xy: tuple[float, float] | None = None  # what the face was aimed at
    aim_normal: np.ndarray | None = None  # the aimed face's normal (toward the ball)
    reaim: bool = False  # aim the face again from a rollout of the body shortly before the contact
    predicted_vel: np.ndarray | None = None  # the rollout's paddle velocity at the contact step
    why_other: str | None = None  # why the stroke is not of the commanded skill (None: it is, or none was)
    spin: str = ""  # the spin its face was aimed to give (a directed shot's; "" none)

    def aim_face(self, ball_pos, n: np.ndarray, miss_m: float) -> None:
        """Aim the contact at the face normal `n` (toward the ball at `ball_pos`): the paddle's centre where that
        face touches the ball, the turn from the clip's face at the contact (`at_contact`), the landing miss."""
        c = self.at_contact
        n_clip = c.paddle_rot[:, 2]  # the forehand face's normal
        face = 1.0 if np.dot(n, n_clip) > 0 else -1.0
        want = np.asarray(ball_pos) - (BALL.radius_m + PADDLE.blade_half_thickness_m) * np.asarray(n)
        self.paddle_shift = want - c.paddle_pos
        self.face_turn = turn_between(n_clip, face * np.asarray(n))
        self.aim_normal = np.asarray(n, float)
        self.aim_miss_m = miss_m

    def sample(self, t_s: float) -> TrackSample:
        """The clip at `t_s`; after `slow_from_s` its time runs at `slow` (the follow-through, slowed:
        it decides nothing about the ball and its deceleration is what the hips cannot hold)."""
        if self.hold:
            s = self.track.sample(0.0, self.yaw, self.shift)
        elif t_s <= self.slow_from_s:
            s = self.track.sample(t_s - self.t0_s, self.yaw, self.shift)
        else:
            k = self.slow
            s = self.track.sample(
                self.slow_from_s - self.t0_s + k * (t_s - self.slow_from_s), self.yaw, self.shift
            )
            for name in ("qvel", "com_vel", "paddle_vel", "paddle_angvel"):
                setattr(s, name, k * getattr(s, name))
            for name in ("qacc", "com_acc", "paddle_acc", "paddle_angacc"):
                setattr(s, name, k * k * getattr(s, name))
        s.com = s.com + self.com_offset
        return s

    @property
    def end_s(self) -> float:
        if self.hold:
            return math.inf
        end = self.t0_s + self.track.duration_s
        return end if end <= self.slow_from_s else self.slow_from_s + (end - self.slow_from_s) / self.slow


@dataclass
class Blend:
    """From what the body followed into a new segment over `duration_s` from `t0_s`. `source` is the
    segment it followed, still playing (a crossfade: its motion carries on as it fades, so that a new
    stroke planned in a follow-through does not stop the swinging arm in one step), or a sample held
    still (the pose where a blend was cut short)."""

    source: Segment | TrackSample
    t0_s: float
    duration_s: float

    def done(self, t_s: float) -> bool:
        return t_s >= self.t0_s + self.duration_s

    def apply(self, t_s: float, target: TrackSample, source_now: TrackSample | None) -> TrackSample:
        """`target` (the new segment's sample at `t_s`) blended from the source: a held sample, or for a
        segment `source_now`, its sample at `t_s` as the caller follows it (centre of mass adjusted)."""
        w = float(np.clip((t_s - self.t0_s) / self.duration_s, 0.0, 1.0))
        if isinstance(self.source, TrackSample):
            return blend_sample(self.source, target, w)
        return blend_sample(source_now, target, w, moving=True)
