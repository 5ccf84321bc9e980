"""The ball world: ball, arena and paddles stepped at about 1 kHz in MuJoCo's threaded batch.

The players' bodies live in a slower world (sim_backend.world.body_world). Here each paddle is a free
body whose pose and velocity are written from the player's hand (or the floating-paddle planner)
before every block of ball substeps; between writes it coasts at constant velocity. Its mass is
scaled up so the 2.7 g ball's push on it is negligible, as it is on a hand-held paddle.

Contacts are explicit pairs with damping-only references (stiffness 0, damping (1+e)/dt) and
speculative contacts (MuJoCo's ENBL_SPECULATIVE), so even a 35 m/s ball meets the surface within one
substep and never tunnels. MuJoCo's contact detects the impact and keeps the ball out; the impulse is
then set exactly, right after that substep: the normal relative velocity reversed with restitution e,
and Coulomb friction on the contact point's slip up to the cone (the Nakashima rebound model's
sliding/rolling switch). docs/physics.md says why MuJoCo's own impulse is not kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np

from sim_backend.world import quat
from sim_backend.world.arena import add_arena
from sim_backend.world.contact import friction_impulse
from sim_backend.world.dimensions import AIR, BALL, GRAVITY_MPS2, NET, PADDLE, TABLE
from sim_backend.world.paddle import BLADE_GEOM, add_paddle
from sim_backend.world.physics import BallPhysics

BALL_GEOM = "ball"
PADDLE_MASS_SCALE = 100.0
PARK_POS = ((-6.0, -3.0, 0.5), (6.0, 3.0, 0.5))


def _damping_solref(restitution: float, dt: float) -> list[float]:
    # Direct (negative) solref: stiffness 0, damping (1+e)/dt, slightly under one step for stability.
    return [0.0, -(1.0 + restitution) * 0.995 / dt]


SOLIMP_STIFF = [0.995, 0.995, 0.001, 0.5, 2.0]


def build_ball_spec(n_paddles: int = 2, physics: BallPhysics = BallPhysics()) -> mujoco.MjSpec:
    """Spec of the ball world: arena, ball (free body first in qpos), then `n_paddles` free paddles."""
    spec = mujoco.MjSpec()
    spec.modelname = "ball_world"
    opt = spec.option
    opt.timestep = physics.timestep_s
    opt.gravity = [0.0, 0.0, -GRAVITY_MPS2]
    opt.density = AIR.density_kgpm3
    opt.viscosity = AIR.viscosity_pas
    # Semi-implicit Euler: at 1/1200 s the drag is far from stiff (dt * 2b|v|/m < 0.01 at 35 m/s),
    # flights stay within 3 mm of RK4 over 2 m, and it costs half of implicitfast's fluid derivatives.
    opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    opt.iterations = 30
    if physics.speculative:
        opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SPECULATIVE)
    # Without this MuJoCo answers a NaN ball by silently resetting that world to qpos0 (ball over the
    # net, time 0); the divergence checks must see the NaN to void the point.
    opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    arena = add_arena(spec, collide=False)

    ball = spec.worldbody.add_body(name="ball", pos=[0, 0, 1.0])
    ball.add_freejoint(name="ball")
    ball.explicitinertial = True
    ball.mass = BALL.mass_kg
    ball.inertia = [BALL.inertia_kgm2] * 3
    ball.ipos = [0.0, 0.0, 0.0]
    ball.iquat = [1.0, 0.0, 0.0, 0.0]
    ball.add_geom(
        name=BALL_GEOM,
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[BALL.radius_m, 0, 0],
        rgba=[1.0, 0.55, 0.1, 1.0],
        contype=0,
        conaffinity=0,
        mass=0.0,
        density=0.0,
        fluid_ellipsoid=1,
        fluid_coefs=[
            physics.drag_coefficient / 2,
            0.25,
            physics.angular_drag_coefficient,
            1.0,
            physics.magnus_coefficient,
        ],
    )
    # Explicit pairs decide every ball contact; nothing else in this world collides.
    dt = physics.timestep_s
    pairs = [
        (arena.table, physics.table_restitution, physics.table_friction),
        (arena.net, physics.net_restitution, physics.net_friction),
        (arena.posts[0], physics.net_restitution, physics.net_friction),
        (arena.posts[1], physics.net_restitution, physics.net_friction),
        (arena.floor, physics.floor_restitution, physics.floor_friction),
    ]
    for k in range(n_paddles):
        body = spec.worldbody.add_body(name=f"paddle{k}", pos=list(PARK_POS[k % 2]), gravcomp=1.0)
        body.add_freejoint(name=f"paddle{k}")
        add_paddle(body, f"p{k}_", dims=PADDLE, collide=False)
        pairs.append((f"p{k}_{BLADE_GEOM}", physics.paddle_restitution, physics.paddle_friction))
    contact_fields = (
        (1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND))
        | (1 << int(mujoco.mjtConDataField.mjCONDATA_FORCE))
        | (1 << int(mujoco.mjtConDataField.mjCONDATA_DIST))
        | (1 << int(mujoco.mjtConDataField.mjCONDATA_NORMAL))
    )
    for geom, restitution, _friction in pairs:
        # condim 1: MuJoCo handles the normal impulse; friction is applied by sim_backend.world.contact.
        spec.add_pair(
            name=f"ball_{geom}",
            geomname1=BALL_GEOM,
            geomname2=geom,
            condim=1,
            solref=_damping_solref(restitution, dt),
            solimp=SOLIMP_STIFF,
        )
        sensor = spec.add_sensor(
            name=f"contact_{geom}",
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_GEOM,
            objname=BALL_GEOM,
            reftype=mujoco.mjtObj.mjOBJ_GEOM,
            refname=geom,
        )
        sensor.intprm[0] = contact_fields
        sensor.intprm[1] = 0
        sensor.intprm[2] = 1
    return spec


def build_ball_model(n_paddles: int = 2, physics: BallPhysics = BallPhysics()) -> mujoco.MjModel:
    """Compiled ball world; paddle masses scaled by PADDLE_MASS_SCALE (see module docstring)."""
    model = build_ball_spec(n_paddles, physics).compile()
    for k in range(n_paddles):
        bid = model.body(f"paddle{k}").id
        model.body_mass[bid] *= PADDLE_MASS_SCALE
        model.body_inertia[bid] *= PADDLE_MASS_SCALE
    # Refresh the constants derived from mass (dof_M0, invweight0): stale ones blew up spinning paddles.
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return model


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) in (w, x, y, z)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


SENSOR_WIDTH = 8  # found, force (3), dist, normal (3) per contact sensor
SURFACE_TABLE, SURFACE_NET, SURFACE_FLOOR = 0, 1, 2


def surface_kinds(n_paddles: int) -> np.ndarray:
    """Surface code per contact pair, in build order: 0 table, 1 net (net and posts), 2 floor, 3+k paddle k."""
    return np.array(
        [SURFACE_TABLE, SURFACE_NET, SURFACE_NET, SURFACE_NET, SURFACE_FLOOR]
        + [3 + k for k in range(n_paddles)]
    )


@dataclass
class BallContacts:
    """Contacts found in one `BallWorld.advance` call, one row per contact (at most one per env)."""

    env: np.ndarray  # (c,) env index
    surface: np.ndarray  # (c,) 0 table, 1 net, 2 floor, 3 + k paddle k
    t_s: np.ndarray  # (c,) time the ball reached the surface
    pos: np.ndarray  # (c, 3) ball centre at that time
    normal: np.ndarray  # (c, 3) unit normal from the surface to the ball
    vel_in: np.ndarray  # (c, 3) ball velocity before the contact
    vel_out: np.ndarray  # (c, 3) after it, friction included
    spin_in: np.ndarray  # (c, 3) world angular velocity before
    spin_out: np.ndarray  # (c, 3) after


class BallWorld:
    """N ball worlds stepped together; the ball's and paddles' states are live (n, ...) arrays."""

    def __init__(
        self, n_envs: int, n_paddles: int = 2, physics: BallPhysics = BallPhysics(), nthread: int = 1
    ) -> None:
        if n_envs < 1:
            raise ValueError(f"n_envs must be at least 1, got {n_envs}")
        self.physics = physics
        self.n_envs = n_envs
        self.n_paddles = n_paddles
        self.model = build_ball_model(n_paddles, physics)
        self.batch = mujoco.batch.Batch(self.model, n_envs, nthread=nthread)
        self.qpos = self.batch.bind("qpos")
        self.qvel = self.batch.bind("qvel")
        self.time = self.batch.bind("time")
        self.dt_s = physics.timestep_s
        self.surface_kind = surface_kinds(n_paddles)
        friction = [physics.table_friction] + [physics.net_friction] * 3 + [physics.floor_friction]
        self.surface_friction = np.array(friction + [physics.paddle_friction] * n_paddles)
        restitution = (
            [physics.table_restitution] + [physics.net_restitution] * 3 + [physics.floor_restitution]
        )
        self.surface_restitution = np.array(restitution + [physics.paddle_restitution] * n_paddles)
        # Balls put somewhere by set_ball since the last advance: their contacts can't be dated back
        # into the previous block (they weren't there).
        self._placed = np.ones(n_envs, dtype=bool)

    # ---- state access -------------------------------------------------------------------------
    @property
    def ball_pos(self) -> np.ndarray:
        return self.qpos[:, 0:3]

    @property
    def ball_quat(self) -> np.ndarray:
        return self.qpos[:, 3:7]

    @property
    def ball_vel(self) -> np.ndarray:
        return self.qvel[:, 0:3]

    def ball_spin(self) -> np.ndarray:
        """World-frame angular velocity of the ball (free-joint qvel holds it in the body frame)."""
        rot = quat_to_mat(self.qpos[:, 3:7])
        return np.einsum("nij,nj->ni", rot, self.qvel[:, 3:6])

    def paddle_pose(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        a = 7 + 7 * k
        return self.qpos[:, a : a + 3], self.qpos[:, a + 3 : a + 7]

    def set_ball(self, ids, pos, vel, spin_world=None) -> None:
        """Place the ball(s) `ids` at `pos` with velocity `vel` and world angular velocity `spin_world`."""
        ids = np.atleast_1d(np.asarray(ids, dtype=int))
        pos = np.broadcast_to(np.asarray(pos, dtype=float), (len(ids), 3))
        vel = np.broadcast_to(np.asarray(vel, dtype=float), (len(ids), 3))
        spin = np.zeros((len(ids), 3)) if spin_world is None else np.broadcast_to(spin_world, (len(ids), 3))
        _check_finite("ball position", pos)
        _check_finite("ball velocity", vel)
        _check_finite("ball spin", spin)
        self._placed[ids] = True
        self.qpos[ids, 0:3] = pos
        self.qpos[ids, 3:7] = (1.0, 0.0, 0.0, 0.0)
        self.qvel[ids, 0:3] = vel
        self.qvel[ids, 3:6] = spin  # identity orientation: body frame = world frame

    def set_paddle(self, k: int, ids, pos, quat, vel, angvel_world) -> None:
        """Write paddle k's pose and velocity in envs `ids` (it coasts at that velocity until the next write)."""
        ids = np.atleast_1d(np.asarray(ids, dtype=int))
        n = len(ids)
        quat = np.broadcast_to(np.asarray(quat, dtype=float), (n, 4))
        quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
        rot = quat_to_mat(quat)
        a, v = 7 + 7 * k, 6 + 6 * k
        self.qpos[ids, a : a + 3] = np.broadcast_to(pos, (n, 3))
        self.qpos[ids, a + 3 : a + 7] = quat
        self.qvel[ids, v : v + 3] = np.broadcast_to(vel, (n, 3))
        self.qvel[ids, v + 3 : v + 6] = np.einsum("nji,nj->ni", rot, np.broadcast_to(angvel_world, (n, 3)))

    def set_paddle_one(self, k: int, env: int, pos, quat_wxyz, vel, angvel_world) -> None:
        """`set_paddle` for one env from plain tuples (the per-frame path of a single match)."""
        a, v = 7 + 7 * k, 6 + 6 * k
        q = self.qpos[env]
        q[a : a + 3] = pos
        q[a + 3 : a + 7] = quat_wxyz
        qv = self.qvel[env]
        qv[v : v + 3] = vel
        qv[v + 3 : v + 6] = quat.rotate(quat.conj(tuple(quat_wxyz)), tuple(angvel_world))

    def ball_spin_one(self, env: int) -> tuple[float, float, float]:
        """World angular velocity of one env's ball."""
        q = self.qpos[env]
        return quat.rotate((q[3], q[4], q[5], q[6]), tuple(self.qvel[env, 3:6]))

    def park_paddle(self, k: int, ids) -> None:
        """Move paddle k out of play (floating players between shots keep theirs elsewhere)."""
        self.set_paddle(k, ids, PARK_POS[k % 2], (1, 0, 0, 0), (0, 0, 0), (0, 0, 0))

    # ---- stepping -----------------------------------------------------------------------------
    def advance(self, n_substeps: int) -> BallContacts:
        """Step every env `n_substeps` substeps in C threads; apply contact friction; return the contacts.

        Afterwards `substep_qpos` / `substep_qvel` (n, n_substeps, ...) hold the state after each
        substep, friction included, for callers that sample frames inside the block.
        """
        dt = self.dt_s
        start_qpos = self.qpos.copy()
        start_qvel = self.qvel.copy()
        t0 = self.time.copy()
        rec = self.batch.rollout(n_substeps, record=("qpos", "qvel", "sensordata"))
        self.substep_qpos, self.substep_qvel = rec["qpos"], rec["qvel"]
        placed, self._placed = self._placed, np.zeros(self.n_envs, dtype=bool)
        n, k = self.n_envs, n_substeps
        sensors = rec["sensordata"].reshape(n, k, len(self.surface_kind), SENSOR_WIDTH)
        pushing = sensors[..., 1] > 0.0  # normal force of each pair at each substep
        touched = pushing.any(axis=-1)
        env = np.nonzero(touched.any(axis=-1))[0]
        if len(env) == 0:
            return _no_contacts()
        j = np.argmax(touched[env], axis=-1)  # first substep with a contact
        pair = np.argmax(sensors[env, j, :, 1], axis=-1)
        row = sensors[env, j, pair]
        normal = -row[:, 5:8]  # the sensor's normal points from the ball into the surface
        dist = row[:, 4]
        prev_qpos = np.where((j > 0)[:, None], rec["qpos"][env, np.maximum(j - 1, 0)], start_qpos[env])
        prev_qvel = np.where((j > 0)[:, None], rec["qvel"][env, np.maximum(j - 1, 0)], start_qvel[env])
        post_qpos, post_qvel = rec["qpos"][env, j], rec["qvel"][env, j]
        pos_in, vel_in = prev_qpos[:, 0:3], prev_qvel[:, 0:3]
        spin_in = np.einsum("nij,nj->ni", quat_to_mat(prev_qpos[:, 3:7]), prev_qvel[:, 3:6])
        spin_post = np.einsum("nij,nj->ni", quat_to_mat(post_qpos[:, 3:7]), post_qvel[:, 3:6])
        surface = self.surface_kind[pair]
        surface_vel = np.zeros((len(env), 3))
        for p in range(self.n_paddles):
            on = surface == 3 + p
            if np.any(on):
                a, v = 7 + 7 * p, 6 + 6 * p
                rot = quat_to_mat(prev_qpos[on, a + 3 : a + 7])
                omega = np.einsum("nij,nj->ni", rot, prev_qvel[on, v + 3 : v + 6])
                lever = pos_in[on] - BALL.radius_m * normal[on] - prev_qpos[on, a : a + 3]
                surface_vel[on] = prev_qvel[on, v : v + 3] + np.cross(omega, lever)
        v_rel = vel_in - surface_vel
        approach = np.sum(v_rel * normal, axis=-1)
        mj_dv = np.sum((post_qvel[:, 0:3] - vel_in) * normal, axis=-1) - dt * (
            normal @ self.model.opt.gravity
        )
        # MuJoCo's contact detects the impact and keeps the ball out of the surface; the impulse itself is
        # set exactly: speculative contacts on a paddle sliding along its face put the contact point off
        # the ball's centre line (a torque, and a normal change up to 20 % short), and implicitfast's
        # drag derivative scales every velocity change by about 1 % at smash speeds (docs/physics.md).
        normal_dv = -(1.0 + self.surface_restitution[pair]) * np.minimum(approach, 0.0)
        dv_friction, dspin = friction_impulse(v_rel, spin_in, normal, normal_dv, self.surface_friction[pair])
        dv = dv_friction + (normal_dv - mj_dv)[:, None] * normal
        # A normal force on a sphere has no torque: drop the spin MuJoCo's contact gave it.
        dspin_total = dspin + (spin_in - spin_post)
        vel_out = post_qvel[:, 0:3] + dv
        # Time of impact within the substep: a speculative contact's gap over the closing speed. A contact
        # found only once the ball already overlapped the surface (dist < 0: slow approaches, under about
        # a radius per substep, get no speculative contact) began that much earlier, in the previous
        # substep: date it back, and move the ball out as if it had bounced then (it left up to
        # (1 + e) x one substep of approach too deep, 10 mm for an 8 m/s drop).
        closing = np.maximum(-approach, 1e-9)
        earliest = np.where((j == 0) & placed[env], 0.0, -dt)
        frac = np.maximum(np.minimum(dist / closing, dt), earliest)
        late_shift = (vel_out - vel_in) * np.maximum(-frac, 0.0)[:, None]
        # The substeps from the contact on ran without the tangential impulse: add it, and its displacement.
        after = np.arange(k)[None, :] >= j[:, None]  # (c, k)
        steps_since = np.maximum(np.arange(k)[None, :] - j[:, None] + 1, 0) * dt
        sub_qpos, sub_qvel = self.substep_qpos[env], self.substep_qvel[env]
        sub_qvel[:, :, 0:3] += after[..., None] * dv[:, None, :]
        sub_qpos[:, :, 0:3] += (
            steps_since[..., None] * dv[:, None, :] + after[..., None] * late_shift[:, None, :]
        )
        rot_sub = quat_to_mat(sub_qpos[:, :, 3:7])
        sub_qvel[:, :, 3:6] += after[..., None] * np.einsum("nkji,nj->nki", rot_sub, dspin_total)
        self.substep_qpos[env], self.substep_qvel[env] = sub_qpos, sub_qvel
        self.qpos[env, 0:3] = sub_qpos[:, -1, 0:3]
        self.qvel[env, 0:6] = sub_qvel[:, -1, 0:6]
        t_contact = t0[env] + j * dt + frac
        return BallContacts(
            env=env,
            surface=surface,
            t_s=t_contact,
            pos=pos_in + vel_in * frac[:, None],
            normal=normal,
            vel_in=vel_in,
            vel_out=vel_out,
            spin_in=spin_in,
            spin_out=spin_in + dspin,
        )


def _no_contacts() -> BallContacts:
    e3 = np.zeros((0, 3))
    return BallContacts(np.zeros(0, int), np.zeros(0, int), np.zeros(0), e3, e3, e3, e3, e3, e3)


def _check_finite(what: str, a: np.ndarray) -> None:
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be finite, got {np.asarray(a).tolist()}")


def table_contact_height_m() -> float:
    """Height of the ball centre when it touches the table top."""
    return TABLE.surface_z_m + BALL.radius_m


def net_top_z_m() -> float:
    return TABLE.surface_z_m + NET.height_m
