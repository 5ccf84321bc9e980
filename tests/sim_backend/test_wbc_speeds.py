"""The whole-body QP's joint-speed bounds and the crossfade between strokes."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from sim_backend.skill.motion_clip import load_clip
from sim_backend.wbc import tasks as T
from sim_backend.wbc.body import BodyController, Command
from sim_backend.wbc.track import ClipTrack, TrackSample, blend_sample
from sim_backend.world.body_world import READY_KEY, build_body_world
from sim_backend.world.humanoid import PlayerConfig

MOTIONS = Path(__file__).resolve().parents[2] / "presets" / "motions"


def _jerk_the_paddle(limit: float | None) -> tuple[float, float, bool]:
    """0.2 s standing (the keyframe's feet settle into the floor), then 0.4 s with the paddle's goal 0.35 m
    to the side of where the ready pose holds it (weight 100): the fastest any hinge moved in MuJoCo then,
    the paddle's distance from its goal at the end, and whether the body still stands."""
    world = build_body_world([PlayerConfig()], motors=[True])
    m, p = world.model, world.players[0]
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(READY_KEY).id)
    body = BodyController(m, p)
    if limit is not None:
        body.qp.speed_limits = np.full(31, limit)
    s = ClipTrack(load_clip(MOTIONS / "ready.npz"), PlayerConfig()).sample(0.0)
    mujoco.mj_forward(m, d)
    goal = T.PaddleGoal(d.site_xpos[p.paddle_site_id] + np.array([0.1, 0.35, 0.1]), s.paddle_rot,
                        np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))  # fmt: skip
    fastest = 0.0
    for i in range(int(0.6 / m.opt.timestep)):
        moving = i * m.opt.timestep >= 0.2
        cmd = Command(s, paddle=goal, paddle_weight=100.0) if moving else Command(s)
        log = body.step(float(d.time), d, cmd)
        assert not log.status.startswith("no solution")
        mujoco.mj_step(m, d)
        if moving:
            fastest = max(fastest, float(np.max(np.abs(d.qvel[p.joint_qvel]))))
    miss = float(np.linalg.norm(d.site_xpos[p.paddle_site_id] - goal.pos))
    return fastest, miss, bool(d.qpos[p.root_qpos.start + 2] > 0.85)


def test_hinges_stay_within_their_speed_limits_where_a_paddle_goal_jerks_the_arm() -> None:
    fastest, miss, standing = _jerk_the_paddle(None)
    assert fastest > 8.0 and standing  # the goal does swing a hinge at twice the limit below
    fastest, miss, standing = _jerk_the_paddle(4.0)
    assert fastest <= 4.0 * 1.02 and standing
    assert miss < 0.03  # slower, but the paddle still gets there


def _sample(q0: float, v: float, a: float, com_x: float, quat_sign: float = 1.0) -> TrackSample:
    qpos = np.full(38, q0)
    qpos[3:7] = quat_sign * np.array([1.0, 0.0, 0.0, 0.0])
    z3 = np.zeros(3)
    return TrackSample(qpos, np.full(37, v), np.full(37, a), np.array([com_x, 0.0, 0.9]), np.array([v, 0.0, 0.0]),
                       np.array([a, 0.0, 0.0]), z3, np.eye(3), z3, z3, z3, z3, np.zeros((2, 3)),
                       np.zeros((2, 3, 3)))  # fmt: skip


def test_a_crossfade_carries_the_old_motion_and_ends_on_the_new() -> None:
    # Smooth weight 3w^2 - 2w^3: 0 at w = 0, 0.5 at w = 0.5, 0.84375 at w = 0.75, 1 at w = 1.
    for w, k in ((0.0, 0.0), (0.5, 0.5), (0.75, 0.84375), (1.0, 1.0)):
        # The old segment moving (q 0.2, v 3, a -10), the new one (q 0.6, v -1, a 4); its root turned by
        # the quaternion's other sign (the same rotation).
        out = blend_sample(_sample(0.2, 3.0, -10.0, 0.1, -1.0), _sample(0.6, -1.0, 4.0, 0.3), w, moving=True)
        np.testing.assert_allclose(out.qpos[7:], 0.2 + k * 0.4)
        np.testing.assert_allclose(out.qpos[3:7], [1.0, 0.0, 0.0, 0.0])
        np.testing.assert_allclose(out.qvel, 3.0 - k * 4.0)
        np.testing.assert_allclose(out.qacc, -10.0 + k * 14.0)
        np.testing.assert_allclose(out.com[0], 0.1 + k * 0.2)
        np.testing.assert_allclose(out.com_vel[0], 3.0 - k * 4.0)
        # Held still (the old behaviour for a pose): its rates count as zero.
        still = blend_sample(_sample(0.2, 3.0, -10.0, 0.1), _sample(0.6, -1.0, 4.0, 0.3), w)
        np.testing.assert_allclose(still.qvel, -k)
        np.testing.assert_allclose(still.qacc, 4.0 * k)
