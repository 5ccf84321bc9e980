"""Changes of stance as discrete steps: which foot lifts when, where it lands, and the swing between.

A stance is where both soles stand (their centres, world). Going from one to another moves each foot
that must move more than `min_move_m`, one at a time, the one with the longer way first; each step is
a double-support shift of weight (`shift_s`) and then a swing (`swing_s`) along a minimum-jerk path on
the floor with a `lift_m` bump. Planned backward from when the new stance must be reached.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StepTiming:
    shift_s: float = 0.12  # weight onto the stance foot before a lift
    swing_s: float = 0.3
    settle_s: float = 0.08  # after the last landing, before the new stance is needed
    lift_m: float = 0.05
    min_move_m: float = 0.02
    max_step_m: float = 0.5  # one step's reach on the floor
    # A step that lifts right after another lands (the body already moving) shifts its weight this long
    # (None: `shift_s`); each foot steps at most `steps_per_foot` times in one change of stance.
    next_shift_s: float | None = None
    steps_per_foot: int = 1

    def shift_after(self, k: int) -> float:
        """The weight shift before the `k`-th step (0: the first) of one change of stance."""
        return self.shift_s if k == 0 or self.next_shift_s is None else self.next_shift_s

    def fit(self, t_start_s, t_done_s):
        """How many steps one after another, from `t_start_s`, land by `t_done_s - settle_s` (floats, or
        arrays of `t_done_s`: an array of counts)."""
        t = np.asarray(t_done_s, float) - self.settle_s - t_start_s
        first = self.shift_s + self.swing_s
        if self.next_shift_s is None:
            n = np.floor(t / first + 1e-9)
        else:
            n = np.where(
                t < first - 1e-9, 0.0, 1.0 + np.floor((t - first) / (self.next_shift_s + self.swing_s) + 1e-9)
            )
        n = np.maximum(n, 0).astype(int)
        return int(n) if n.ndim == 0 else n


@dataclass(frozen=True)
class FootStep:
    foot: int  # 0 right, 1 left
    t_lift_s: float
    t_land_s: float
    start: np.ndarray  # sole centre (3,)
    end: np.ndarray
    lift_m: float
    shift_s: float | None = None  # its weight shift before the lift (None: the balance plan's own)

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The swing foot's position, velocity and acceleration at `t_s` (clamped to the swing)."""
        dur = self.t_land_s - self.t_lift_s
        u = float(np.clip((t_s - self.t_lift_s) / dur, 0.0, 1.0))
        # Minimum jerk on the floor: s = 10u^3 - 15u^4 + 6u^5.
        s = u**3 * (10 - 15 * u + 6 * u * u)
        ds = 30 * u * u * (1 - u) ** 2 / dur
        dds = 60 * u * (1 - u) * (1 - 2 * u) / dur**2
        d = self.end - self.start
        pos, vel, acc = self.start + s * d, ds * d, dds * d
        # Height: a sin^2 bump (zero velocity at lift and landing).
        pos = pos.copy()
        pos[2] += self.lift_m * np.sin(np.pi * u) ** 2
        vel = vel.copy()
        vel[2] += self.lift_m * np.pi * np.sin(2 * np.pi * u) / dur
        acc = acc.copy()
        acc[2] += self.lift_m * 2 * np.pi**2 * np.cos(2 * np.pi * u) / dur**2
        return pos, vel, acc


def steps_needed(feet_now: np.ndarray, feet_goal: np.ndarray, timing: StepTiming = StepTiming()) -> list[int]:
    """The feet to move, one entry per step (a way longer than `max_step_m` takes two): the foot that
    leads in the direction of the move first (the right foot for a move to the right), so the feet
    never cross."""
    ways = np.linalg.norm(feet_goal[:, 0:2] - feet_now[:, 0:2], axis=1)
    move = (feet_goal - feet_now)[:, 0:2].mean(axis=0)
    lead = feet_now[:, 0:2] @ move  # how far each foot is along the move
    order = [int(f) for f in np.argsort(-lead) if ways[f] > timing.min_move_m]
    out = []
    for f in order:
        out += [f] * int(np.ceil(ways[f] / timing.max_step_m))
    return out


def duration_s(n_steps: int, timing: StepTiming = StepTiming()) -> float:
    """How long `n_steps` steps take, from the first shift of weight to the settled new stance."""
    return 0.0 if n_steps == 0 else n_steps * (timing.shift_s + timing.swing_s) + timing.settle_s


def plan_steps(feet_now: np.ndarray, feet_goal: np.ndarray, t_done_s: float, t_now_s: float,
               timing: StepTiming = StepTiming()) -> list[FootStep] | None:  # fmt: skip
    """The steps from `feet_now` to `feet_goal` (2, 3), ending `settle_s` before `t_done_s`; started as
    late as that allows but not before `t_now_s`. None when they do not fit in the time."""
    order = steps_needed(feet_now, feet_goal, timing)
    if not order:
        return []
    total = duration_s(len(order), timing)
    start = t_done_s - total
    if start < t_now_s - 1e-9:
        return None
    steps, where = [], np.array(feet_now, float)
    t = start
    for k, f in enumerate(order):
        n_same = order.count(f)
        done_same = order[:k].count(f)
        # A long way in equal parts.
        goal = feet_now[f] + (feet_goal[f] - feet_now[f]) * (done_same + 1) / n_same
        t_lift = t + timing.shift_s
        t_land = t_lift + timing.swing_s
        steps.append(FootStep(f, t_lift, t_land, where[f].copy(), np.array(goal, float), timing.lift_m))
        where[f] = goal
        t = t_land
    return steps
