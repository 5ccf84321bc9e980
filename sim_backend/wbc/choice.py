"""Which stroke to play at a ball, chosen for the feet: of the skill's variations and the ball's strikable
instants, the one whose stance the feet can reach in the time (sim_backend.wbc.stance), so that what
the steps cannot do (the stance residual, which the arm must reach) is smallest; then the foot travel,
the contact-height mismatch (the clips keep their contact height) and a late start.

The reaching variations (the contact 0.22 m beside the skill's usual one; `WbcPlayerConfig.reach`, off by
default) are there for a commanded skill whose usual stance the feet cannot reach in time: they are tried
only for the skill asked for, never for the skill the ball suits (no skill asked, or giving way).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sim_backend.ballistics.flight import BallState
from sim_backend.skill.ball_control import BallControl, StrokeChoice, choose_skill
from sim_backend.skill.catalog import check_skill
from sim_backend.skill.reference import Placement, rot_z
from sim_backend.wbc.footsteps import StepTiming
from sim_backend.wbc.stance import reach_ends


@dataclass(frozen=True)
class ChoiceCosts:
    residual: float = 4.0  # per metre of stance the steps cannot reach (the larger foot's)
    travel: float = 0.3  # per metre the feet travel
    height: float = 2.0  # per metre of contact-height mismatch
    late: float = 1.0  # per second the clip starts late (part-way)
    max_residual_m: float = 0.35  # beyond this the commanded skill gives way to another
    state_stride: int = 2  # every this-many predicted ball states are tried


@dataclass
class StanceChoice:
    choice: StrokeChoice
    residual_m: float
    cost: float


class StanceChooser:
    def __init__(self, control: BallControl, feet0: dict[int, np.ndarray], timing: StepTiming,
                 steps_before_contact_s: float, costs: ChoiceCosts = ChoiceCosts(),
                 forward_limit: dict[int, float] | None = None,
                 reaching: dict[str, list] | None = None) -> None:  # fmt: skip
        """`feet0[id(stroke)]`: (2, 3) the stroke clip's soles at its first frame, clip frame.
        `forward_limit[id(stroke)]`: how far toward the net (m, along the facing) the stroke's clip may be
        placed (the player holds it back there, and the arm reaches the rest); the chooser counts what is
        held back as stance the feet cannot reach.
        `reaching[skill]`: its reaching variations, tried (after its usual ones) only when it is commanded."""
        self.control = control
        self.feet0 = feet0
        self.timing = timing
        self.before = steps_before_contact_s
        # After `choose` gave the commanded skill up for another: how far its best stance was beyond what
        # the steps reach (inf: none of its strokes could start in time); None when it did not.
        self.gave_way_m: float | None = None
        self.costs = costs
        self.forward_limit = forward_limit or {}
        self.reaching = reaching or {}

    def _ranked(self, states: Sequence[BallState], now_s: float, facing_yaw: float, feet_now: np.ndarray,
                t_free_s: float, skill: str | None, lateral_sign: float, body_xy) -> list[StanceChoice]:  # fmt: skip
        """Each stroke variation at its best ball instant, cheapest first."""
        k, limits = self.costs, self.control.config
        rot = rot_z(facing_yaw)
        body = np.array([body_xy[0], body_xy[1], 0.0])
        feet_now = np.asarray(feet_now, float)
        # Every (ball instant, variation) pair the clip can still start for, then their stances at once.
        pairs, goals, t_done, lateness, heights, held = [], [], [], [], [], []
        ahead = rot[:, 0]
        for s in states[:: k.state_stride]:
            b = np.asarray(s.pos, float)
            sk = skill or choose_skill(rot.T @ (b - body), lateral_sign)
            for stroke in self.control.library.strokes[sk] + (self.reaching.get(sk, []) if skill else []):
                lead = s.t_s - now_s - stroke.contact_s
                if lead < -limits.max_late_s:
                    continue
                c = rot @ stroke.contact_pos
                shift = np.array([b[0] - c[0], b[1] - c[1], 0.0])
                limit = self.forward_limit.get(id(stroke))
                over = 0.0 if limit is None else max(float(shift @ ahead) - limit, 0.0)
                held.append(over)
                shift = shift - over * ahead
                pairs.append((sk, stroke, s, shift))
                goals.append(self.feet0[id(stroke)] @ rot.T + shift)
                t_done.append(s.t_s - self.before)
                lateness.append(max(-lead, 0.0))
                heights.append(abs(b[2] - c[2]))
        if not pairs:
            return []
        goals = np.array(goals)
        end = reach_ends(feet_now, goals, t_free_s, np.array(t_done), facing_yaw, self.timing)
        miss = end - goals[:, :, 0:2]
        residual = np.sqrt(np.sum(miss * miss, axis=2)).max(axis=1) + np.array(held)
        walk = end - feet_now[:, 0:2]
        travel = np.sqrt(np.sum(walk * walk, axis=2)).sum(axis=1)
        cost = (
            k.residual * residual
            + k.travel * travel
            + k.height * np.array(heights)
            + k.late * np.array(lateness)
        )
        best: dict[int, StanceChoice] = {}
        for i in np.argsort(
            cost, kind="stable"
        ).tolist():  # each variation at its cheapest instant (the first)
            sk, stroke, s, shift = pairs[i]
            if id(stroke) not in best:
                best[id(stroke)] = StanceChoice(StrokeChoice(sk, stroke, s.t_s, s, facing_yaw, shift, None),
                                                float(residual[i]), float(cost[i]))  # fmt: skip
        return sorted(best.values(), key=lambda c: c.cost)

    def _best(self, *args) -> StanceChoice | None:
        ranked = self._ranked(*args)
        return ranked[0] if ranked else None

    def _aimed(self, found: StanceChoice, facing_yaw: float, target_xy) -> StanceChoice:
        """`found` with `BallControl`'s aim: a small yaw of the whole stroke toward `target_xy`."""
        ch = found.choice
        yaw, landing = self.control._aim(ch.stroke, ch.ball, facing_yaw, target_xy)
        shift = Placement.at_contact(ch.stroke, ch.t_contact_s, np.asarray(ch.ball.pos), yaw).shift
        aimed = StrokeChoice(ch.skill, ch.stroke, ch.t_contact_s, ch.ball, yaw, shift, landing)
        return StanceChoice(aimed, found.residual_m, found.cost)

    def alternatives(self, states: Sequence[BallState], now_s: float, facing_yaw: float, feet_now: np.ndarray,
                     t_free_s: float, target_xy, skill: str | None, lateral_sign: float, body_xy,
                     n: int = 2) -> list[StanceChoice]:  # fmt: skip
        """After `choose`'s pick, in cost order (aimed): the next `n` variations of the commanded skill
        (within `max_residual_m`), then the first `n` of whichever skill suits the ball."""
        args = (states, now_s, facing_yaw, feet_now, t_free_s)
        mine = self._ranked(*args, skill, lateral_sign, body_xy)
        mine = [c for c in mine[1:] if c.residual_m <= self.costs.max_residual_m][:n]
        other = self._ranked(*args, None, lateral_sign, body_xy)[: 2 * n] if skill is not None else []
        seen = {id(c.choice.stroke) for c in mine}
        other = [c for c in other if id(c.choice.stroke) not in seen][:n]
        return [self._aimed(c, facing_yaw, target_xy) for c in mine + other]

    def choose(self, states: Sequence[BallState], now_s: float, facing_yaw: float, feet_now: np.ndarray,
               t_free_s: float, target_xy, skill: str | None, lateral_sign: float, body_xy) -> StanceChoice | None:  # fmt: skip
        """The stroke for one of `states` (the commanded `skill`'s, unless its best leaves more than
        `max_residual_m` to the arm and another skill's does better), aimed at `target_xy` with a small
        yaw of the whole stroke (`BallControl`'s aim)."""
        if skill is not None:
            check_skill(skill)
        best = self._best(states, now_s, facing_yaw, feet_now, t_free_s, skill, lateral_sign, body_xy)
        self.gave_way_m = None
        if skill is not None and (best is None or best.residual_m > self.costs.max_residual_m):
            other = self._best(states, now_s, facing_yaw, feet_now, t_free_s, None, lateral_sign, body_xy)
            if other is not None and (best is None or other.cost < best.cost):
                self.gave_way_m = math.inf if best is None else best.residual_m
                best = other
        if best is None:
            return None
        return self._aimed(best, facing_yaw, target_xy)
