"""Task-space inverse dynamics: one QP per 240 Hz body step, joint torques out, no external force ever.

Variables x = (qacc (37), beta (32)): the body's generalised accelerations and, at 4 corners of each
sole, the weights of the 4 edges of a friction pyramid (mu 0.8). Hard constraints: the 6 floating-base
rows of M qacc + h = Jc^T E beta (the feet are the only thing that pushes the body), a planted foot's
6-D acceleration damps its velocity to zero, beta >= 0 (0 on a swing foot), at least `min_foot_force_n`
under each planted foot, |tau| within the motors' limits, in double support the capture point
`capture_horizon_s` ahead inside the support polygon, the limbs' gaps to the trunk and each other and
the body's to the table top and the net (sim_backend.wbc.self_contact), and the hinges' speeds. Costs:
weighted task accelerations (paddle, swing foot, centre of mass through the contact forces, pelvis
orientation, centroidal angular momentum, posture) and a small regularisation. daqp solves it (~70 variables).

Numbers that made this stand on this body and these clips are in ../shared/FACTS.md ("Controlling this
humanoid") and docs/wbc.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import daqp
import mujoco
import numpy as np

from sim_backend.wbc.self_contact import (
    SelfContactConfig,
    box_bound,
    gap,
    limb_pairs,
    obstacle_gap,
    obstacle_pairs,
    reach,
)
from sim_backend.world.body_world import PlayerIndex
from sim_backend.world.dimensions import GRAVITY_MPS2
from sim_backend.world.humanoid import FOOT_GEOMS, joint_gains, joint_ranges_rad

CORNERS_PER_FOOT = 4
EDGES = 4
BIG = 1e9


@dataclass(frozen=True)
class QPConfig:
    """Contact model, limits and regularisation of the QP."""

    friction: float = 0.8  # pyramid slope (the floor's MuJoCo friction is 1.0)
    sole_fraction: float = 0.7  # contact corners at this fraction of the sole's half-size
    min_foot_force_n: float = 60.0  # an unloaded "planted" foot slides
    foot_damping_per_s: float = 20.0  # a planted foot's acceleration = -this * its velocity
    torque_fraction: float = 1.0  # of the motors' limits
    capture_horizon_s: float = 0.3
    # Joint limits as bounds on qacc: a hinge must be able to stop at its limit within this horizon
    # (q + qd T + qacc T^2 / 2 inside the range), so the QP reaches a face or a pose with the joints
    # that can still move instead of pressing one into its (soft) limit. 0 turns them off.
    limit_horizon_s: float = 0.02
    limit_margin_rad: float = 0.01
    soft_feet_weight: float = 1e4  # fallback before dropping the torque limits (0: none)
    # Joint speeds (`InverseDynamicsQP.speed_limits`) as bounds on qacc: at most the limit `speed_horizon_s`
    # ahead; a joint already faster slows by at most `speed_decel_max` (a bound the torques can meet).
    speed_horizon_s: float = 0.05
    speed_decel_max: float = 300.0
    capture_margin_m: float = 0.01
    # The limbs kept off the trunk and each other (sim_backend.wbc.self_contact; None: not modelled).
    self_contact: SelfContactConfig | None = SelfContactConfig()
    qacc_reg: float = 1e-4
    force_reg: float = 1e-7


@dataclass
class Task:
    """A cost w * |A x - b|^2 on x = (qacc, beta)."""

    name: str
    a: np.ndarray
    b: np.ndarray
    weight: float


@dataclass
class Solution:
    qacc: np.ndarray  # (37,)
    beta: np.ndarray  # (32,)
    tau: np.ndarray  # (31,) joint torques (N m)
    forces: np.ndarray  # (8, 3) corner forces, world frame (N)
    corners: np.ndarray  # (8, 3) corner positions
    status: str  # "ok", "torque limits dropped", or why it failed
    root_residual: np.ndarray = field(default_factory=lambda: np.zeros(6))  # M qacc + h - Jc^T f, root rows


def pyramid(mu: float) -> np.ndarray:
    """(3, 4) the edges of a friction pyramid around +z: n +- mu t for t = x, y."""
    return np.array([[mu, -mu, 0.0, 0.0], [0.0, 0.0, mu, -mu], [1.0, 1.0, 1.0, 1.0]])


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def convex_hull(points: np.ndarray) -> np.ndarray:
    """(k, 2) the convex hull of 2-D points, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(map(tuple, np.asarray(points, float)))
    if len(pts) <= 2:
        return np.array(pts)

    def half(seq):
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2:
                (x1, y1), (x2, y2) = out[-2], out[-1]
                if (x2 - x1) * (p[1] - y1) - (y2 - y1) * (p[0] - x1) > 1e-12:
                    break
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(reversed(pts))
    return np.array(lower[:-1] + upper[:-1])


def polygon_halfplanes(hull: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(k, 2), (k,): n_i . p <= d_i for points `margin` inside the counter-clockwise polygon `hull`."""
    normals, offsets = [], []
    for i in range(len(hull)):
        a, b = hull[i], hull[(i + 1) % len(hull)]
        edge = b - a
        n = np.array([edge[1], -edge[0]]) / max(np.linalg.norm(edge), 1e-12)  # outward for CCW
        normals.append(n)
        offsets.append(float(n @ a) - margin)
    return np.array(normals), np.array(offsets)


class InverseDynamicsQP:
    """The QP of one player of a body world (its 37 dofs); `solve` once per body step after mj_forward."""

    def __init__(self, model: mujoco.MjModel, player: PlayerIndex, config: QPConfig = QPConfig()) -> None:
        self.model = model
        self.p = player
        self.cfg = config
        self.dofs = slice(player.root_qvel.start, player.joint_qvel.stop)
        self.nv = self.dofs.stop - self.dofs.start
        self.nb = 2 * CORNERS_PER_FOOT * EDGES
        self.n = self.nv + self.nb
        self.edges = pyramid(config.friction)
        self.limits = (
            np.array([g.force_limit_nm for g in joint_gains(player.config)]) * config.torque_fraction
        )
        self.foot_geoms = player.foot_geom_ids
        self.foot_bodies = np.array([model.geom_bodyid[g] for g in self.foot_geoms])
        half = model.geom_size[self.foot_geoms[0]]
        f = config.sole_fraction
        self.corner_local = np.array(
            [[sx * f * half[0], sy * f * half[1], -half[2]] for sx in (1, -1) for sy in (1, -1)]
        )
        self.ranges = joint_ranges_rad(player.config) + np.array(
            [config.limit_margin_rad, -config.limit_margin_rad]
        )
        # (31,) the hinges' speeds (rad/s) the QP keeps within (None: any). Without them the QP reaches a
        # paddle goal with whatever joint is cheapest: free arms, neck and wrists at 40-100 rad/s, flailing
        # into the body and tipping it (docs/wbc.md, "Joint speeds").
        self.speed_limits: np.ndarray | None = None
        self.pelvis = int(player.body_ids[0])
        self.mass = float(model.body_subtreemass[self.pelvis])
        self._full_m = np.zeros((model.nv, model.nv))
        self._jp = np.zeros((3, model.nv))
        self._jr = np.zeros((3, model.nv))
        # beta -> the 8 corner forces (24, 32), and -> their sum (3, 32): the same every step.
        self.e_block = np.kron(np.eye(8), self.edges)
        self.force_sum = np.tile(self.edges, (1, 8))
        self.corner_pos = np.zeros((8, 3))
        self.limb_pairs = limb_pairs(model, player.body_ids, player.prefix) if config.self_contact else []
        # Pairs further apart than their shapes' reach plus the activation distance are skipped in one
        # array operation per step.
        self._pair_a = np.array([pr.a for pr in self.limb_pairs], int)
        self._pair_b = np.array([pr.b for pr in self.limb_pairs], int)
        self._pair_reach = (
            (reach(model)[self._pair_a] + reach(model)[self._pair_b]) if self.limb_pairs else np.zeros(0)
        )
        sc = config.self_contact
        # The body's spheres and capsules against the table top and the net (fixed in the world).
        self.obstacle_pairs = (
            obstacle_pairs(model, player.body_ids) if sc is not None and sc.obstacles else []
        )
        self._obs_a = np.array([pr.a for pr in self.obstacle_pairs], int)
        self._obs_b = np.array([pr.b for pr in self.obstacle_pairs], int)
        self._obs_reach = reach(model)[self._obs_a] if self.obstacle_pairs else np.zeros(0)
        assert FOOT_GEOMS == ("right_foot", "left_foot")

    # -- kinematic quantities --------------------------------------------------------------------------

    def jacobians(self, data: mujoco.MjData, point: np.ndarray, body: int, dot: bool = False) -> tuple:
        """(6, 37) J (linear; angular) of a point fixed to `body`, and with `dot` also Jdot @ qvel (6,)."""
        mujoco.mj_jac(self.model, data, self._jp, self._jr, point, body)
        j = np.vstack([self._jp[:, self.dofs], self._jr[:, self.dofs]])
        if not dot:
            return j, None
        mujoco.mj_jacDot(self.model, data, self._jp, self._jr, point, body)
        jd = np.vstack([self._jp[:, self.dofs], self._jr[:, self.dofs]])
        return j, jd @ data.qvel[self.dofs]

    def corners(self, data: mujoco.MjData, foot: int) -> np.ndarray:
        """(4, 3) the contact corners of a sole (0: right, 1: left), world frame."""
        g = self.foot_geoms[foot]
        return data.geom_xpos[g] + self.corner_local @ data.geom_xmat[g].reshape(3, 3).T

    def begin(self, data: mujoco.MjData) -> None:
        """Once per step after mj_forward: the subtree velocities and momenta (mj_forward leaves them
        out) and the sole corners (`corner_pos`, right foot's first)."""
        mujoco.mj_subtreeVel(self.model, data)
        self.corner_pos = np.vstack([self.corners(data, 0), self.corners(data, 1)])

    def com(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Centre of mass and its velocity (after `begin`)."""
        return data.subtree_com[self.pelvis].copy(), data.subtree_linvel[self.pelvis].copy()

    def angular_momentum(self, data: mujoco.MjData) -> np.ndarray:
        """Angular momentum about the centre of mass (after `begin`)."""
        return data.subtree_angmom[self.pelvis].copy()

    # -- the QP ----------------------------------------------------------------------------------------

    def solve(
        self, data: mujoco.MjData, planted: tuple[bool, bool], tasks: list[Task], capture: bool = True
    ) -> Solution:
        """Torques for this step (after `begin`). `planted`: right, left foot on the floor. `tasks`: costs on x."""
        m, d, cfg = self.model, data, self.cfg
        mujoco.mj_fullM(m, d, self._full_m)
        mass_matrix = self._full_m[self.dofs, self.dofs]
        h = d.qfrc_bias[self.dofs] - d.qfrc_passive[self.dofs]
        nv, nb = self.nv, self.nb
        corner_pos = self.corner_pos
        jc = np.zeros((24, nv))  # corner linear Jacobians
        for c in range(8):
            mujoco.mj_jac(m, d, self._jp, None, corner_pos[c], self.foot_bodies[c // CORNERS_PER_FOOT])
            jc[3 * c : 3 * c + 3] = self._jp[:, self.dofs]
        # Generalised contact force = Jc^T f, f_c = E beta_c: the map from beta, (37, 32).
        e_block = self.e_block
        jc_e = jc.T @ e_block
        rows_eq, b_eq = [np.hstack([mass_matrix[0:6], -jc_e[0:6]])], [-h[0:6]]
        for foot in (0, 1):
            if not planted[foot]:
                continue
            g = self.foot_geoms[foot]
            j, jdq = self.jacobians(d, d.geom_xpos[g], self.foot_bodies[foot], dot=True)
            vel = j @ d.qvel[self.dofs]
            rows_eq.append(np.hstack([j, np.zeros((6, nb))]))
            b_eq.append(-cfg.foot_damping_per_s * vel - jdq)
        a_eq, b_eq = np.vstack(rows_eq), np.concatenate(b_eq)
        root_eq, root_b = a_eq[:6], b_eq[:6]  # the floating base alone (planted feet as costs: a fallback)
        # Inequalities by kind: torques, the force under each planted foot, the capture point.
        blocks = {
            "torque": (np.hstack([mass_matrix[6:], -jc_e[6:]]), -self.limits - h[6:], self.limits - h[6:])
        }
        per_foot = CORNERS_PER_FOOT * EDGES
        force_rows = []
        for foot in (0, 1):
            if planted[foot]:
                row = np.zeros(self.n)
                row[nv + foot * per_foot : nv + (foot + 1) * per_foot] = 1.0  # every edge has n.e = 1
                force_rows.append(row)
        if force_rows:
            k = len(force_rows)
            blocks["force"] = (np.array(force_rows), np.full(k, cfg.min_foot_force_n), np.full(k, BIG))
        if capture and all(planted):
            blocks["capture"] = self._capture_rows(d, corner_pos)
        clear = self._obstacle_rows(d)
        if clear is not None:
            blocks["obstacles"] = clear
        apart = self._self_contact_rows(d)
        if apart is not None:
            blocks["self contact"] = apart
        # Simple bounds: qacc free, beta >= 0 (= 0 under a swing foot).
        lo_x = np.concatenate([np.full(nv, -BIG), np.zeros(nb)])
        hi_x = np.concatenate(
            [np.full(nv, BIG), np.repeat([BIG if planted[f] else 0.0 for f in (0, 1)], per_foot)]
        )
        lo_j, hi_j = lo_x.copy(), hi_x.copy()
        if cfg.limit_horizon_s > 0:
            h_s = cfg.limit_horizon_s
            q, qd = d.qpos[self.p.joint_qpos], d.qvel[self.p.joint_qvel]
            lo_j[6:nv] = 2.0 * (self.ranges[:, 0] - q - qd * h_s) / (h_s * h_s)
            hi_j[6:nv] = 2.0 * (self.ranges[:, 1] - q - qd * h_s) / (h_s * h_s)
        if self.speed_limits is not None:
            qd = d.qvel[self.p.joint_qvel]
            t_v, cap = cfg.speed_horizon_s, cfg.speed_decel_max
            hi_v = np.maximum((self.speed_limits - qd) / t_v, -cap)
            lo_v = np.minimum((-self.speed_limits - qd) / t_v, cap)
            lo_j[6:nv] = np.maximum(lo_j[6:nv], lo_v)
            hi_j[6:nv] = np.maximum(np.minimum(hi_j[6:nv], hi_v), lo_j[6:nv])
        hess = np.zeros((self.n, self.n))
        grad = np.zeros(self.n)
        for t in tasks:
            hess += t.weight * t.a.T @ t.a
            grad -= t.weight * t.a.T @ t.b
        hess[np.arange(nv), np.arange(nv)] += cfg.qacc_reg
        hess[np.arange(nv, self.n), np.arange(nv, self.n)] += cfg.force_reg
        x, status = self._qp(hess, grad, a_eq, b_eq, list(blocks.values()), lo_j, hi_j)
        for margin, what in (
            ("capture", "capture point"),
            ("obstacles", "table clearance"),
            ("self contact", "self-contact gap"),
        ):
            # The margins first, in this order: the torque limits are the body's, these are margins.
            if x is None and margin in blocks:
                del blocks[margin]
                x, _ = self._qp(hess, grad, a_eq, b_eq, list(blocks.values()), lo_j, hi_j)
                status = f"{what} dropped" if x is not None else status
        if x is None and cfg.soft_feet_weight > 0 and len(a_eq) > 6:
            # The planted feet's no-acceleration rows as a heavy cost instead, within the torque limits:
            # a foot may then roll or slip a little where holding it still needs more torque than the
            # motors have (after a fast stroke, measured: the torque limits were dropped on 75-135 of the
            # 144 steps after the contacts of the forehand drives that fell).
            w = cfg.soft_feet_weight
            soft_h = hess + w * a_eq[6:].T @ a_eq[6:]
            soft_g = grad - w * a_eq[6:].T @ b_eq[6:]
            x, _ = self._qp(soft_h, soft_g, root_eq, root_b, list(blocks.values()), lo_j, hi_j)
            status = "feet soft" if x is not None else status
        if x is None:
            # Without the torque limits (the torques are then clipped) and the capture point; then
            # without the joint limits too (MuJoCo's own soft limits still hold the joints).
            kept = [v for key, v in blocks.items() if key == "force"]
            x, fallback = self._qp(hess, grad, a_eq, b_eq, kept, lo_j, hi_j)
            if x is None:
                x, fallback = self._qp(hess, grad, a_eq, b_eq, kept, lo_x, hi_x)
            if x is None:
                return Solution(np.zeros(nv), np.zeros(nb), np.zeros(len(self.limits)), np.zeros((8, 3)),
                                corner_pos, f"no solution ({status}; without limits: {fallback})")  # fmt: skip
            status = "torque limits dropped"
        qacc, beta = x[:nv], x[nv:]
        tau = np.clip(mass_matrix[6:] @ qacc + h[6:] - jc_e[6:] @ beta, -self.limits, self.limits)
        forces = (e_block @ beta).reshape(8, 3)
        residual = mass_matrix[0:6] @ qacc + h[0:6] - jc_e[0:6] @ beta
        return Solution(qacc, beta, tau, forces, corner_pos, status, residual)

    def empty(self) -> Solution:
        """A solution of zeros (for a step that solved nothing)."""
        return Solution(np.zeros(self.nv), np.zeros(self.nb), np.zeros(len(self.limits)), np.zeros((8, 3)),
                        self.corner_pos.copy(), "no solution")  # fmt: skip

    def _capture_rows(self, d: mujoco.MjData, corners: np.ndarray):
        """Capture point `capture_horizon_s` ahead, as a function of the CoM acceleration a = F/m - g:
        cp = c + v T + a T^2 / 2 + (v + a T) / omega, inside the support polygon shrunk by the margin."""
        cfg = self.cfg
        com, vel = self.com(d)
        height = max(com[2] - float(np.min(corners[:, 2])), 0.3)
        omega = math.sqrt(GRAVITY_MPS2 / height)
        t = cfg.capture_horizon_s
        k = 0.5 * t * t + t / omega  # d cp / d a
        cp0 = com[0:2] + vel[0:2] * (t + 1.0 / omega)
        normals, offsets = polygon_halfplanes(convex_hull(corners[:, 0:2]), cfg.capture_margin_m)
        # a_xy = (sum of forces)_xy / m: the x, y rows of the edges summed over corners.
        force_xy = self.force_sum[0:2] / self.mass  # (2, 32)
        row = np.zeros((len(normals), self.n))
        row[:, self.nv :] = k * normals @ force_xy
        return row, np.full(len(normals), -BIG), offsets - normals @ cp0

    def _self_contact_rows(self, d: mujoco.MjData):
        """gap'' = n.(a_b - a_a) >= -kp (gap - margin) - kd gap' for each limb pair nearer than the
        activation distance (None: none is)."""
        if not self.limb_pairs:
            return None
        cfg = self.cfg.self_contact
        rows = []
        centres = d.geom_xpos
        bound = np.linalg.norm(centres[self._pair_a] - centres[self._pair_b], axis=1) - self._pair_reach
        for k in np.flatnonzero(bound <= cfg.activation_m):
            pair = self.limb_pairs[k]
            g, normal, pa, pb = gap(self.model, d, pair)
            if g > cfg.activation_m:
                continue
            ja, jda = self.jacobians(d, pa, int(self.model.geom_bodyid[pair.a]), dot=True)
            jb, jdb = self.jacobians(d, pb, int(self.model.geom_bodyid[pair.b]), dot=True)
            rows.append(
                self._gap_row(d, normal @ (jb[0:3] - ja[0:3]), g, float(normal @ (jdb[0:3] - jda[0:3])))
            )
        return self._gap_block(rows)

    def _obstacle_rows(self, d: mujoco.MjData):
        """The same rows for the body's spheres and capsules against the table top and the net, which do
        not move: gap'' = n . a_limb, n from the obstacle toward the limb (None: none is near)."""
        if not self.obstacle_pairs:
            return None
        cfg = self.cfg.self_contact
        rows = []
        near = box_bound(self.model, d, self._obs_a, self._obs_b) - self._obs_reach
        for k in np.flatnonzero(near <= cfg.activation_m):
            pair = self.obstacle_pairs[k]
            g, away, point = obstacle_gap(self.model, d, pair)
            if g > cfg.activation_m:
                continue
            ja, jda = self.jacobians(d, point, int(self.model.geom_bodyid[pair.a]), dot=True)
            rows.append(self._gap_row(d, away @ ja[0:3], g, float(away @ jda[0:3])))
        return self._gap_block(rows)

    def _gap_row(self, d: mujoco.MjData, j: np.ndarray, g: float, jdq: float) -> tuple[np.ndarray, float]:
        """gap'' = j qacc + jdq >= -kp (gap - margin) - kd gap', gap' = j qd: (the row on x, its lower bound)."""
        cfg = self.cfg.self_contact
        row = np.zeros(self.n)
        row[: self.nv] = j
        return row, -cfg.kp * (g - cfg.margin_m) - cfg.kd * float(j @ d.qvel[self.dofs]) - jdq

    @staticmethod
    def _gap_block(rows: list[tuple[np.ndarray, float]]):
        if not rows:
            return None
        return np.array([r for r, _ in rows]), np.array([lo for _, lo in rows]), np.full(len(rows), BIG)

    def _qp(self, hess, grad, a_eq, b_eq, blocks, lo_x, hi_x):
        a = np.vstack([a_eq, *(blk[0] for blk in blocks)])
        upper = np.concatenate([hi_x, b_eq, *(blk[2] for blk in blocks)])
        lower = np.concatenate([lo_x, b_eq, *(blk[1] for blk in blocks)])
        n_in = sum(len(blk[1]) for blk in blocks)
        sense = np.concatenate([np.zeros(self.n), np.full(len(b_eq), 5), np.zeros(n_in)]).astype(np.int32)
        x, _, flag, _ = daqp.solve(
            np.ascontiguousarray(hess), np.ascontiguousarray(grad), np.ascontiguousarray(a),
            np.ascontiguousarray(upper), np.ascontiguousarray(lower), sense,
        )  # fmt: skip
        if flag < 1:
            return None, f"daqp exit flag {flag}"
        return np.asarray(x), "ok"
