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
    axis_gap,
    box_bound,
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
    """A cost w * |A x[col : col + A's width] - b|^2 on x = (qacc, beta): most tasks touch only the
    accelerations (col 0, 37 wide) or only the contact forces (col 37), and the QP adds only that block."""

    name: str
    a: np.ndarray
    b: np.ndarray
    weight: float
    col: int = 0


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
    return np.array(_hull(np.asarray(points, float).tolist()))


def _hull(points: list) -> list[tuple[float, float]]:
    """`convex_hull` on Python floats (it runs every body step on 8 points)."""
    pts = sorted(map(tuple, points))
    if len(pts) <= 2:
        return pts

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
    return lower[:-1] + upper[:-1]


def polygon_halfplanes(hull, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(k, 2), (k,): n_i . p <= d_i for points `margin` inside the counter-clockwise polygon `hull`."""
    pts = hull.tolist() if isinstance(hull, np.ndarray) else hull
    normals, offsets = [], []
    for i in range(len(pts)):
        (ax, ay), (bx, by) = pts[i], pts[(i + 1) % len(pts)]
        ex, ey = bx - ax, by - ay
        length = max(math.hypot(ex, ey), 1e-12)
        nx, ny = ey / length, -ex / length  # outward for CCW
        normals.append((nx, ny))
        offsets.append(nx * ax + ny * ay - margin)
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
        self._j6 = np.zeros((6, model.nv))  # rows 0:3 and 3:6 are each contiguous for mj_jac
        self._fromto = np.zeros(6)
        self._duals: dict[str, np.ndarray] = {}  # the last solution's multipliers by block (see `_qp`)
        self._geom_body = model.geom_bodyid.tolist()
        # beta -> the 8 corner forces (24, 32), and -> their sum (3, 32): the same every step.
        self.e_block = np.kron(np.eye(8), self.edges)
        self.force_sum = np.tile(self.edges, (1, 8))
        # (3, 12): row j is skew(unit_j) @ edges, flattened: an arm r's moments of the 4 edges are
        # (r @ edge_moments).reshape(3, 4).
        self.edge_moments = np.stack([(skew(u) @ self.edges).ravel() for u in np.eye(3)])
        per_foot = CORNERS_PER_FOOT * EDGES
        self._edges_per_foot = np.tile(self.edges, (1, CORNERS_PER_FOOT))  # (3, 16)
        force_rows = np.zeros((2, self.n))  # the total normal force under each sole (every edge has n.e = 1)
        for foot in (0, 1):
            force_rows[foot, self.nv + foot * per_foot : self.nv + (foot + 1) * per_foot] = 1.0
        self._force_blocks = {  # by (right, left) planted: at least min_foot_force_n under each planted sole
            both: (
                force_rows[[f for f in (0, 1) if both[f]]],
                np.full(sum(both), config.min_foot_force_n),
                np.full(sum(both), BIG),
            )  # fmt: skip
            for both in ((True, True), (True, False), (False, True))
        }
        # x's bounds by (right, left) planted: qacc free, beta >= 0, and = 0 under a swing foot.
        self._bounds = {
            both: (
                np.concatenate([np.full(self.nv, -BIG), np.zeros(self.nb)]),
                np.concatenate(
                    [np.full(self.nv, BIG), np.repeat([BIG if b else 0.0 for b in both], per_foot)]
                ),
            )
            for both in ((True, True), (True, False), (False, True), (False, False))
        }
        self._regularisation = np.diag(
            np.concatenate([np.full(self.nv, config.qacc_reg), np.full(self.nb, config.force_reg)])
        )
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
        self._obs_frames: tuple[np.ndarray, np.ndarray] | None = None
        static = all(int(model.body_weldid[model.geom_bodyid[b]]) == 0 for b in self._obs_b.tolist())
        assert static, "the table and the net must be fixed in the world"
        assert FOOT_GEOMS == ("right_foot", "left_foot")

    # -- kinematic quantities --------------------------------------------------------------------------

    def jacobians(self, data: mujoco.MjData, point: np.ndarray, body: int, dot: bool = False,
                  linear: bool = False) -> tuple:  # fmt: skip
        """(6, 37) J (linear; angular) of a point fixed to `body`, and with `dot` also Jdot @ qvel (6,);
        with `linear` only their first 3 rows."""
        if linear:
            jp = self._jp
            mujoco.mj_jac(self.model, data, jp, None, point, body)
            j = jp[:, self.dofs].copy()
            if not dot:
                return j, None
            mujoco.mj_jacDot(self.model, data, jp, None, point, body)
            return j, jp[:, self.dofs] @ data.qvel[self.dofs]
        buf = self._j6
        mujoco.mj_jac(self.model, data, buf[0:3], buf[3:6], point, body)
        j = buf[:, self.dofs].copy()
        if not dot:
            return j, None
        mujoco.mj_jacDot(self.model, data, buf[0:3], buf[3:6], point, body)
        return j, buf[:, self.dofs] @ data.qvel[self.dofs]

    def corners(self, data: mujoco.MjData, foot: int) -> np.ndarray:
        """(4, 3) the contact corners of a sole (0: right, 1: left), world frame."""
        g = self.foot_geoms[foot]
        return data.geom_xpos[g] + self.corner_local @ data.geom_xmat[g].reshape(3, 3).T

    def begin(self, data: mujoco.MjData) -> None:
        """Once per step after mj_forward: the subtree velocities and momenta (mj_forward leaves them
        out) and the sole corners (`corner_pos`, right foot's first)."""
        mujoco.mj_subtreeVel(self.model, data)
        g = self.foot_geoms
        rots = data.geom_xmat[g].reshape(2, 3, 3)  # corner_local @ R^T for both soles at once
        self.corner_pos = (
            np.matmul(self.corner_local, rots.transpose(0, 2, 1)) + data.geom_xpos[g][:, None, :]
        ).reshape(8, 3)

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
        nv, nb, dofs = self.nv, self.nb, self.dofs
        mujoco.mj_fullM(m, d, self._full_m)
        h = d.qfrc_bias[dofs] - d.qfrc_passive[dofs]
        corner_pos = self.corner_pos
        # The equations of motion as rows on x: [M | -Jc^T E] x = tau - h for the 31 hinges, = -h for the
        # root's 6. A corner c of a sole at r_c from its centre has the linear Jacobian Jp - skew(r_c) Jr of
        # the sole's, so its edges' generalised forces are Jc^T E = Jp^T E + Jr^T skew(r_c) E; a swing
        # foot's columns stay 0 (its beta is bound to 0).
        dyn = np.zeros((nv, self.n))
        dyn[:, :nv] = self._full_m[dofs, dofs]
        per_foot = CORNERS_PER_FOOT * EDGES
        foot_rows, foot_b = [], []
        for foot in (0, 1):
            if not planted[foot]:
                continue
            g = self.foot_geoms[foot]
            centre = d.geom_xpos[g]
            j, jdq = self.jacobians(d, centre, self.foot_bodies[foot], dot=True)
            arms = corner_pos[CORNERS_PER_FOOT * foot : CORNERS_PER_FOOT * (foot + 1)] - centre
            moments = (arms @ self.edge_moments).reshape(CORNERS_PER_FOOT, 3, EDGES).transpose(1, 0, 2)
            cols = slice(nv + foot * per_foot, nv + (foot + 1) * per_foot)
            dyn[:, cols] = -(j[0:3].T @ self._edges_per_foot + j[3:6].T @ moments.reshape(3, per_foot))
            foot_rows.append(j)
            foot_b.append(-cfg.foot_damping_per_s * (j @ d.qvel[dofs]) - jdq)
        a_eq = np.zeros((6 + 6 * len(foot_rows), self.n))
        a_eq[0:6] = dyn[0:6]
        for i, j in enumerate(foot_rows):
            a_eq[6 + 6 * i : 12 + 6 * i, :nv] = j  # a planted sole's 6-D acceleration damps its velocity
        b_eq = np.concatenate([-h[0:6], *foot_b])
        root_eq, root_b = a_eq[:6], b_eq[:6]  # the floating base alone (planted feet as costs: a fallback)
        # Inequalities by kind: torques, the force under each planted foot, the capture point.
        blocks = {"torque": (dyn[6:], -self.limits - h[6:], self.limits - h[6:])}
        both = (bool(planted[0]), bool(planted[1]))
        if any(both):
            blocks["force"] = self._force_blocks[both]
        if capture and all(planted):
            blocks["capture"] = self._capture_rows(d, corner_pos)
        clear = self._obstacle_rows(d)
        if clear is not None:
            blocks["obstacles"] = clear
        apart = self._self_contact_rows(d)
        if apart is not None:
            blocks["self contact"] = apart
        # Simple bounds: qacc free, beta >= 0 (= 0 under a swing foot).
        lo_x, hi_x = self._bounds[both]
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
        hess = self._regularisation.copy()
        grad = np.zeros(self.n)
        for t in tasks:
            c0, c1 = t.col, t.col + t.a.shape[1]
            wa = t.weight * t.a
            hess[c0:c1, c0:c1] += wa.T @ t.a
            grad[c0:c1] -= wa.T @ t.b
        x, status = self._qp(hess, grad, a_eq, b_eq, blocks, lo_j, hi_j)
        for margin, what in (
            ("capture", "capture point"),
            ("obstacles", "table clearance"),
            ("self contact", "self-contact gap"),
        ):
            # The margins first, in this order: the torque limits are the body's, these are margins.
            if x is None and margin in blocks:
                del blocks[margin]
                x, _ = self._qp(hess, grad, a_eq, b_eq, blocks, lo_j, hi_j)
                status = f"{what} dropped" if x is not None else status
        if x is None and cfg.soft_feet_weight > 0 and len(a_eq) > 6:
            # The planted feet's no-acceleration rows as a heavy cost instead, within the torque limits:
            # a foot may then roll or slip a little where holding it still needs more torque than the
            # motors have (after a fast stroke, measured: the torque limits were dropped on 75-135 of the
            # 144 steps after the contacts of the forehand drives that fell).
            w = cfg.soft_feet_weight
            soft_h = hess + w * a_eq[6:].T @ a_eq[6:]
            soft_g = grad - w * a_eq[6:].T @ b_eq[6:]
            x, _ = self._qp(soft_h, soft_g, root_eq, root_b, blocks, lo_j, hi_j)
            status = "feet soft" if x is not None else status
        if x is None:
            # Without the torque limits (the torques are then clipped) and the capture point; then
            # without the joint limits too (MuJoCo's own soft limits still hold the joints).
            kept = {key: v for key, v in blocks.items() if key == "force"}
            x, fallback = self._qp(hess, grad, a_eq, b_eq, kept, lo_j, hi_j)
            if x is None:
                x, fallback = self._qp(hess, grad, a_eq, b_eq, kept, lo_x, hi_x)
            if x is None:
                return Solution(np.zeros(nv), np.zeros(nb), np.zeros(len(self.limits)), np.zeros((8, 3)),
                                corner_pos, f"no solution ({status}; without limits: {fallback})")  # fmt: skip
            status = "torque limits dropped"
        qacc, beta = x[:nv], x[nv:]
        wrench = dyn @ x + h  # M qacc + h - Jc^T E beta: the root's 6 (0: no external force), the torques
        tau = np.minimum(np.maximum(wrench[6:], -self.limits), self.limits)
        forces = (self.e_block @ beta).reshape(8, 3)
        return Solution(qacc, beta, tau, forces, corner_pos, status, wrench[0:6])

    def empty(self) -> Solution:
        """A solution of zeros (for a step that solved nothing)."""
        return Solution(np.zeros(self.nv), np.zeros(self.nb), np.zeros(len(self.limits)), np.zeros((8, 3)),
                        self.corner_pos.copy(), "no solution")  # fmt: skip

    def _capture_rows(self, d: mujoco.MjData, corners: np.ndarray):
        """Capture point `capture_horizon_s` ahead, as a function of the CoM acceleration a = F/m - g:
        cp = c + v T + a T^2 / 2 + (v + a T) / omega, inside the support polygon shrunk by the margin."""
        cfg = self.cfg
        com, vel = self.com(d)
        height = max(float(com[2]) - min(corners[:, 2].tolist()), 0.3)
        omega = math.sqrt(GRAVITY_MPS2 / height)
        t = cfg.capture_horizon_s
        k = 0.5 * t * t + t / omega  # d cp / d a
        cp0 = com[0:2] + vel[0:2] * (t + 1.0 / omega)
        normals, offsets = polygon_halfplanes(_hull(corners[:, 0:2].tolist()), cfg.capture_margin_m)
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
        for k in np.flatnonzero(bound <= cfg.activation_m).tolist():
            pair = self.limb_pairs[k]
            g, normal, pa, pb = axis_gap(self.model, d, pair, cfg.activation_m, self._fromto)
            if g > cfg.activation_m:
                continue
            ja, jda = self.jacobians(d, pa, self._geom_body[pair.a], dot=True, linear=True)
            jb, jdb = self.jacobians(d, pb, self._geom_body[pair.b], dot=True, linear=True)
            rows.append(self._gap_row(d, normal @ (jb - ja), g, float(normal @ (jdb - jda))))
        return self._gap_block(rows)

    def _obstacle_rows(self, d: mujoco.MjData):
        """The same rows for the body's spheres and capsules against the table top and the net, which do
        not move: gap'' = n . a_limb, n from the obstacle toward the limb (None: none is near)."""
        if not self.obstacle_pairs:
            return None
        cfg = self.cfg.self_contact
        rows = []
        if self._obs_frames is None:  # the obstacles are fixed in the world: their frames once
            self._obs_frames = (
                d.geom_xpos[self._obs_b].copy(),
                d.geom_xmat[self._obs_b].reshape(-1, 3, 3).copy(),
            )
        near = box_bound(self.model, d, self._obs_a, self._obs_b, self._obs_frames) - self._obs_reach
        for k in np.flatnonzero(near <= cfg.activation_m):
            pair = self.obstacle_pairs[k]
            g, away, point = obstacle_gap(self.model, d, pair)
            if g > cfg.activation_m:
                continue
            ja, jda = self.jacobians(d, point, self._geom_body[pair.a], dot=True, linear=True)
            rows.append(self._gap_row(d, away @ ja, g, float(away @ jda)))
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

    def _qp(self, hess, grad, a_eq, b_eq, blocks: dict, lo_x, hi_x):
        """daqp on x's bounds, the equalities and the inequality `blocks` (name -> rows, lower, upper). It
        starts from the active set of the last solution (the signs of its multipliers, block by block where
        a block has as many rows as then): consecutive steps' active sets are mostly the same, and the
        solves take ~18 iterations instead of ~32 (measured on a rally's QPs: the same solutions to daqp's
        tolerance, 15 % less time)."""
        a = np.vstack([a_eq, *(blk[0] for blk in blocks.values())])
        upper = np.concatenate([hi_x, b_eq, *(blk[2] for blk in blocks.values())])
        lower = np.concatenate([lo_x, b_eq, *(blk[1] for blk in blocks.values())])
        sizes = {"bounds": self.n, "equalities": len(b_eq), **{k: len(blk[1]) for k, blk in blocks.items()}}
        sense = np.zeros(len(upper), np.int32)
        sense[self.n : self.n + len(b_eq)] = 5
        last = self._duals
        start = np.concatenate([
            last[k] if k in last and len(last[k]) == size else np.zeros(size) for k, size in sizes.items()
        ])  # fmt: skip
        x, _, flag, info = daqp.solve(
            np.ascontiguousarray(hess), np.ascontiguousarray(grad), np.ascontiguousarray(a),
            np.ascontiguousarray(upper), np.ascontiguousarray(lower), sense, dual_start=start,
        )  # fmt: skip
        if flag < 1 and flag != -1 and start.any():
            # Not infeasible (which no start changes) but stuck from the carried-over active set (cycling,
            # the iteration limit, an overdetermined start): once more from cold.
            x, _, flag, info = daqp.solve(
                np.ascontiguousarray(hess), np.ascontiguousarray(grad), np.ascontiguousarray(a),
                np.ascontiguousarray(upper), np.ascontiguousarray(lower), sense,
            )  # fmt: skip
        if flag < 1:
            return None, f"daqp exit flag {flag}"
        lam, at = np.asarray(info["lam"]), 0
        for k, size in sizes.items():
            last[k] = lam[at : at + size]
            at += size
        return np.asarray(x), "ok"
