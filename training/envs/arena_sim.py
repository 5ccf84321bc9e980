"""The stepping core shared by the environments: players' paddles and the ball for N envs.

Each control step runs `body_steps` body-world steps (240 Hz, humanoids only); after each, every
paddle is written into the ball world (humanoid paddles from the hand's site, floating paddles moved
along their commanded velocity) and the ball world runs its substeps. All stepping is MuJoCo's
threaded batch; Python only moves arrays between the two worlds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sim_backend.world.ball_world import BallContacts, BallWorld
from sim_backend.world.body_world import build_body_world
from sim_backend.world.humanoid import NUM_ACTUATED_DOF, PlayerConfig
from sim_backend.world.physics import BallPhysics
from training.envs.body_batch import BodyBatch

BODY_DT_S = 1.0 / 240.0
FLOATING_ACTION_SIZE = (
    13  # paddle position (3), orientation quaternion (4), velocity (3), angular velocity (3)
)
PLAYER_KINDS = ("humanoid", "floating")


@dataclass(frozen=True)
class SideSpec:
    """Who plays on one side: a humanoid (with its config) or a floating paddle."""

    kind: str = "humanoid"
    config: PlayerConfig = PlayerConfig()

    def __post_init__(self) -> None:
        if self.kind not in PLAYER_KINDS:
            raise ValueError(f"player kind must be one of {PLAYER_KINDS}, got {self.kind!r}")

    @property
    def action_size(self) -> int:
        return NUM_ACTUATED_DOF if self.kind == "humanoid" else FLOATING_ACTION_SIZE


def _integrate_quat(q: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """Orientations (n, 4) turned by world angular velocities (n, 3) for dt."""
    angle = np.linalg.norm(omega, axis=-1, keepdims=True) * dt
    axis = np.divide(
        omega, np.linalg.norm(omega, axis=-1, keepdims=True), out=np.zeros_like(omega), where=angle > 0
    )
    half = 0.5 * angle
    r = np.concatenate([np.cos(half), axis * np.sin(half)], axis=-1)
    w1, v1 = r[:, :1], r[:, 1:]
    w2, v2 = q[:, :1], q[:, 1:]
    out = np.concatenate(
        [w1 * w2 - np.sum(v1 * v2, -1, keepdims=True), w1 * v2 + w2 * v1 + np.cross(v1, v2)], -1
    )
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


class ArenaSim:
    """Ball world plus, for humanoid sides, a batched body world; one `step` is one control step."""

    def __init__(
        self,
        n_envs: int,
        sides: Sequence[SideSpec],
        physics: BallPhysics = BallPhysics(),
        control_hz: float = 30.0,
        nthread: int = 1,
    ) -> None:
        self.n_envs = n_envs
        self.sides = tuple(sides)
        self.ball = BallWorld(n_envs, n_paddles=len(self.sides), physics=physics, nthread=nthread)
        self.humanoid_sides = [i for i, s in enumerate(self.sides) if s.kind == "humanoid"]
        self.floating_sides = [i for i, s in enumerate(self.sides) if s.kind == "floating"]
        self.bodies = None
        if self.humanoid_sides:
            world = build_body_world(
                [self.sides[i].config for i in self.humanoid_sides], BODY_DT_S, self.humanoid_sides
            )
            self.bodies = BodyBatch(world, n_envs, nthread=nthread)
        steps = 1.0 / (control_hz * BODY_DT_S)
        if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
            raise ValueError(f"control_hz must divide {1 / BODY_DT_S:.0f} Hz, got {control_hz}")
        self.body_steps = round(steps)
        self.ball_substeps = round(BODY_DT_S / physics.timestep_s)
        self.control_dt_s = self.body_steps * BODY_DT_S
        # Floating paddles: the commanded state, advanced along its velocity at every body step.
        self.float_pos = np.zeros((n_envs, len(self.sides), 3))
        self.float_quat = np.tile([1.0, 0.0, 0.0, 0.0], (n_envs, len(self.sides), 1))
        self.float_vel = np.zeros((n_envs, len(self.sides), 3))
        self.float_angvel = np.zeros((n_envs, len(self.sides), 3))

    def set_humanoid_targets(self, side: int, targets: np.ndarray) -> None:
        """PD targets (n, 31) of the humanoid on `side`, held until the next call."""
        p = self.bodies.world.players[self.humanoid_sides.index(side)]
        self.bodies.ctrl[:, p.actuator_ids] = targets

    def set_floating(self, side: int, command: np.ndarray, ids: np.ndarray | None = None) -> None:
        """Floating paddle state (n, 13): position, quaternion, velocity, angular velocity."""
        ids = slice(None) if ids is None else ids
        q = command[:, 3:7]
        norm = np.linalg.norm(q, axis=-1)
        if not np.all(norm > 1e-9):
            raise ValueError(
                f"floating paddle quaternion must be non-zero, got {q[np.argmin(norm)].tolist()}"
            )
        self.float_pos[ids, side] = command[:, 0:3]
        self.float_quat[ids, side] = q / np.linalg.norm(q, axis=-1, keepdims=True)
        self.float_vel[ids, side] = command[:, 7:10]
        self.float_angvel[ids, side] = command[:, 10:13]

    def paddle_states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(n, sides, ...) position, quaternion, velocity and angular velocity of every paddle now."""
        pos, quat = self.float_pos.copy(), self.float_quat.copy()
        vel, angvel = self.float_vel.copy(), self.float_angvel.copy()
        if self.bodies is not None:
            ps = self.bodies.paddles()
            hs = self.humanoid_sides
            pos[:, hs], quat[:, hs], vel[:, hs], angvel[:, hs] = ps.pos, ps.quat, ps.vel, ps.angvel
        return pos, quat, vel, angvel

    def step(self) -> list[BallContacts]:
        """One control step; returns the ball contacts of each body step, in order."""
        contacts = []
        all_envs = np.arange(self.n_envs)
        for _ in range(self.body_steps):
            # Paddles at the start of the block; the ball world steps from there to the next body step.
            pos, quat, vel, angvel = self.paddle_states()
            for k in range(len(self.sides)):
                self.ball.set_paddle(k, all_envs, pos[:, k], quat[:, k], vel[:, k], angvel[:, k])
            contacts.append(self.ball.advance(self.ball_substeps))
            if self.bodies is not None:
                self.bodies.step()
            fs = self.floating_sides
            if fs:
                self.float_pos[:, fs] += self.float_vel[:, fs] * BODY_DT_S
                for k in fs:
                    self.float_quat[:, k] = _integrate_quat(
                        self.float_quat[:, k], self.float_angvel[:, k], BODY_DT_S
                    )
        return contacts
