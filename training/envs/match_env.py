"""The match: two players, a serve, the rules and the score, for N envs.

An episode is one point. At reset the server's ball is tossed from behind its end line (the serve's
strike is the server's policy's job); the referee judges every contact. The point's winner gets
+1 and the loser -1 (a let or a void gives 0 and replays); finished envs start the next point with
the score carried on, and a new match after a match is won.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim_backend.match.referee import Referee, diverged, out_of_area
from sim_backend.match.rules import MatchScore, OutcomeKind
from sim_backend.skill import observations as obs_lib
from sim_backend.world.dimensions import TABLE
from sim_backend.world.physics import BallPhysics
from training.envs.arena_sim import ArenaSim, SideSpec
from training.envs.base import StepResult, VecEnv

TOSS_SPEED_MPS = 2.4


@dataclass(frozen=True)
class MatchEnvConfig:
    """Both players, the ball model, control rate and match format."""

    players: tuple[SideSpec, SideSpec] = (SideSpec(), SideSpec())
    physics: BallPhysics = field(default_factory=BallPhysics)
    control_hz: float = 30.0
    n_games: int = 1
    max_point_s: float = 30.0


class MatchEnv(VecEnv):
    """N matches stepped together; observations and rewards are per player: (n, 2, ...)."""

    def __init__(
        self, n_envs: int, config: MatchEnvConfig = MatchEnvConfig(), seed: int = 0, nthread: int = 1
    ):
        self.n_envs = n_envs
        self.config = config
        self.sim = ArenaSim(n_envs, config.players, config.physics, config.control_hz, nthread)
        self.rngs = [np.random.default_rng([seed, i]) for i in range(n_envs)]
        kinds = [p.kind for p in config.players]
        self.body_sizes = [
            obs_lib.HUMANOID_BODY_SIZE if k == "humanoid" else obs_lib.FLOATING_BODY_SIZE for k in kinds
        ]
        # Both players' observations share one array: the smaller one is zero-padded.
        self.obs_size = max(self.body_sizes) + obs_lib.BALL_SIZE + 6
        self.action_sizes = [p.action_size for p in config.players]
        self.action_size = max(self.action_sizes)
        self.referees = [self._new_referee() for _ in range(n_envs)]
        self.point_s = np.zeros(n_envs)
        self.reset()

    def _new_referee(self) -> Referee:
        return Referee(self.config.physics, MatchScore(0, self.config.n_games))

    def reset(self, ids: np.ndarray | None = None) -> np.ndarray:
        ids = self._ids(ids)
        self._start_points(ids)
        return self._observe()[ids]

    def _start_points(self, ids: np.ndarray) -> None:
        if len(ids) == 0:
            return
        if self.sim.bodies is not None:
            self.sim.bodies.reset_ready(ids)
        for side in self.sim.floating_sides:
            sign = -1.0 if side == 0 else 1.0
            cmd = np.zeros((len(ids), 13))
            cmd[:, 0:3] = (sign * (TABLE.half_length_m + 0.35), 0.0, TABLE.surface_z_m + 0.22)
            cmd[:, 3:7] = (0.7071067811865476, 0.0, -sign * 0.7071067811865476, 0.0)
            self.sim.set_floating(side, cmd, ids)
        for i in ids:
            ref = self.referees[i]
            if ref.score.match_over:
                ref = self.referees[i] = self._new_referee()
            server = ref.score.server
            sign = -1.0 if server == 0 else 1.0
            toss = (
                sign * (TABLE.half_length_m + 0.12),
                self.rngs[i].uniform(-0.35, 0.35),
                TABLE.surface_z_m + 0.14,
            )
            self.sim.ball.set_ball([i], toss, (0.0, 0.0, TOSS_SPEED_MPS))
            ref.serve(float(self.sim.ball.time[i]))
        self.point_s[ids] = 0.0

    def step(self, actions: np.ndarray) -> StepResult:
        """`actions` (n, 2, action_size): each player's row uses its first `action_sizes[k]` entries."""
        actions = self._check_actions(actions, (self.n_envs, 2, self.action_size))
        for side in range(2):
            a = actions[:, side, : self.action_sizes[side]]
            if self.config.players[side].kind == "humanoid":
                self.sim.set_humanoid_targets(side, a)
            else:
                self.sim.set_floating(side, a)
        for contacts in self.sim.step():
            for c in range(len(contacts.env)):
                env = int(contacts.env[c])
                self.referees[env].contact(
                    int(contacts.surface[c]),
                    float(contacts.t_s[c]),
                    contacts.pos[c],
                    contacts.vel_in[c],
                    contacts.vel_out[c],
                    contacts.spin_in[c],
                )
        self.point_s += self.sim.control_dt_s
        ball = self.sim.ball
        bad = diverged(ball.ball_pos, ball.ball_vel)
        gone = out_of_area(ball.ball_pos)
        reward = np.zeros((self.n_envs, 2))
        done = np.zeros(self.n_envs, bool)
        winner = np.full(self.n_envs, -1)
        body_bad = np.zeros(self.n_envs, bool)
        if self.sim.bodies is not None:
            b = self.sim.bodies
            body_bad = ~np.all(np.isfinite(b.qpos), axis=1) | ~np.all(np.isfinite(b.qvel), axis=1)
        for i, ref in enumerate(self.referees):
            t = float(ball.time[i])
            if ref.in_play and bad[i]:
                ref.void(f"diverged: ball position {ball.ball_pos[i].tolist()}", t)
            elif ref.in_play and body_bad[i]:
                ref.void("diverged: a humanoid's state is not finite", t)
            elif ref.in_play and gone[i]:
                ref.left_play(t, ball.ball_pos[i])
            elif ref.in_play and self.point_s[i] > self.config.max_point_s:
                ref.void(f"point longer than max_point_s = {self.config.max_point_s} s", t)
            out = ref.outcome
            if out is not None:
                done[i] = True
                if out.kind == OutcomeKind.POINT:
                    winner[i] = out.winner
                    reward[i, out.winner] = 1.0
                    reward[i, 1 - out.winner] = -1.0
        info = {"winner": winner, "score": np.array([r.score.points for r in self.referees])}
        self._start_points(np.nonzero(done)[0])
        return StepResult(self._observe(), reward, done, info)

    def _observe(self) -> np.ndarray:
        pos, quat, vel, _ = self.sim.paddle_states()
        ball_pos, ball_vel = self.sim.ball.ball_pos, self.sim.ball.ball_vel
        out = np.zeros((self.n_envs, 2, self.obs_size), np.float32)
        roots = []
        parts = []
        for side in range(2):
            if self.config.players[side].kind == "humanoid":
                b = self.sim.bodies
                p = b.world.players[self.sim.humanoid_sides.index(side)]
                body, heading, root = obs_lib.humanoid_body(
                    b.qpos[:, p.root_qpos], b.qvel[:, p.root_qvel], b.qpos[:, p.joint_qpos],
                    b.qvel[:, p.joint_qvel], pos[:, side], quat[:, side], vel[:, side],
                )  # fmt: skip
            else:
                body, heading, root = obs_lib.floating_body(side, pos[:, side], quat[:, side], vel[:, side])
            roots.append(root)
            parts.append((body, heading, root))
        for side, (body, heading, root) in enumerate(parts):
            other = 1 - side
            opponent = np.concatenate(
                [
                    np.einsum("nij,nj->ni", heading, roots[other] - root),
                    np.einsum("nij,nj->ni", heading, pos[:, other] - root),
                ],
                axis=-1,
            )
            row = np.concatenate(
                [body, obs_lib.ball_part(heading, root, pos[:, side], ball_pos, ball_vel), opponent], -1
            )
            out[:, side, : row.shape[1]] = row
        return out
