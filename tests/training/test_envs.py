"""Batched environments (training.envs) against the contract, hand computations and the rules.

Expected numbers come from the VecEnv contract (shapes, dtypes, errors), hand computations (paddle
kinematics, heading-frame vectors, the drill's reward formula, the toss's flight), an independent
MuJoCo evaluation of the body world's kinematics (mj_kinematics / mj_jacSite on a separate MjData),
the RK4 reference of tests/sim_backend/reference_ball.py, and ITTF's serve rule; never from the
environments' own output.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim_backend.ballistics.flight import BallState
from sim_backend.ballistics.launcher import LaunchSpec
from sim_backend.ballistics.planner import RacketPlanner
from sim_backend.players.floating import FloatingPaddlePlayer
from sim_backend.world.ball_world import BallWorld
from sim_backend.world.humanoid import PlayerConfig, joint_names, ready_pose
from tests.sim_backend.reference_ball import rk4_flight
from training.envs import DrillConfig, DrillEnv, MatchEnv, MatchEnvConfig, SideSpec
from training.envs.arena_sim import BODY_DT_S, ArenaSim
from training.envs.drill import FELL, LANDED, RUNNING

# Hand numbers (dimensions.py / docs): table half length 1.37 m, surface 0.76 m, ball radius 0.02 m.
# A floating paddle's ready point is 0.35 m behind its end line, 0.22 m above the surface.
READY_X = 1.37 + 0.35
READY_Z = 0.76 + 0.22
# Its ready orientations: face (+z) toward the opponent, i.e. a 90 degree turn about y.
S = math.sqrt(0.5)
READY_QUAT = ((S, 0.0, S, 0.0), (S, 0.0, -S, 0.0))  # side 0: +z -> +x; side 1: +z -> -x
TOSS_X = 1.37 + 0.12  # the server's toss, 12 cm behind its end line,
TOSS_Z = 0.76 + 0.14  # 14 cm above the surface,
TOSS_VZ = 2.4  # thrown straight up at 2.4 m/s
TARGET_Z = 0.76 + 0.02  # drill targets are at ball-centre height on the surface

FLOAT = SideSpec("floating")
HUMAN = SideSpec("humanoid")
READY_TARGETS = ready_pose(PlayerConfig())  # the docs/bodies.md "ready" column, radians


def hold_command(side: int, n: int) -> np.ndarray:
    """(n, 13) floating commands: the side's ready point and orientation, standing still."""
    a = np.zeros((n, 13))
    a[:, 0:3] = ((-1.0 if side == 0 else 1.0) * READY_X, 0.0, READY_Z)
    a[:, 3:7] = READY_QUAT[side]
    return a


def match_hold(env: MatchEnv) -> np.ndarray:
    """(n, 2, action_size) actions holding both players still in their ready poses."""
    a = np.zeros((env.n_envs, 2, env.action_size))
    for side, spec in enumerate(env.config.players):
        if spec.kind == "humanoid":
            a[:, side, :31] = READY_TARGETS
        else:
            a[:, side, :13] = hold_command(side, env.n_envs)
    return a


def drill_hold(env: DrillEnv) -> np.ndarray:
    if env.humanoid:
        return np.tile(READY_TARGETS, (env.n_envs, 1))
    return hold_command(0, env.n_envs)


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def mat_of_quat(q: np.ndarray) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, dtype=float) / np.linalg.norm(q))
    return m.reshape(3, 3)


class Kinematics:
    """The body world's paddle site evaluated independently (own MjData, mj_kinematics / mj_jacSite)."""

    def __init__(self, sim: ArenaSim, player: int = 0) -> None:
        self.model = sim.bodies.model
        self.data = mujoco.MjData(self.model)
        self.site = sim.bodies.world.players[player].paddle_site_id

    def site_pose(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.site].copy(), self.data.site_xmat[self.site].reshape(3, 3).copy()

    def site_velocity(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        jacp, jacr = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, self.data, jacp, jacr, self.site)
        return jacp @ qvel, jacr @ qvel


def swing_targets(k: int, dt: float, n: int = 1) -> np.ndarray:
    """Ready pose with the playing arm swinging (shoulder_y and elbow, 2 Hz): the hand moves ~1-2 m/s."""
    names = joint_names(PlayerConfig())
    t = np.tile(READY_TARGETS, (n, 1))
    phase = 2 * math.pi * 2.0 * k * dt
    t[:, names.index("right_shoulder_y")] -= 1.0 * math.sin(phase)
    t[:, names.index("right_elbow")] += 0.8 * math.sin(phase)
    return t


# ---- the VecEnv contract ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("player", "obs_size", "action_size"),
    # Humanoid: 1 + 6 + 3 + 3 + 31 + 31 + 9 body, 9 ball, 3 target; floating: 9 body + 9 + 3.
    [(HUMAN, 84 + 9 + 3, 31), (FLOAT, 9 + 9 + 3, 13)],
    ids=["humanoid", "floating"],
)
def test_drill_vecenv_contract(player: SideSpec, obs_size: int, action_size: int) -> None:
    n = 3
    env = DrillEnv(n, DrillConfig(player=player), seed=1)
    assert (env.obs_size, env.action_size) == (obs_size, action_size)
    obs = env.reset()
    assert obs.shape == (n, obs_size) and obs.dtype == np.float32 and np.all(np.isfinite(obs))
    rng = np.random.default_rng(0)
    for _ in range(12):
        a = drill_hold(env)
        if env.humanoid:
            a = a + 0.1 * rng.standard_normal(a.shape)
        r = env.step(a)
        assert r.obs.shape == (n, obs_size) and r.obs.dtype == np.float32
        assert np.all(np.isfinite(r.obs))
        assert r.reward.shape == (n,) and np.all(np.isfinite(r.reward))
        assert r.done.shape == (n,) and r.done.dtype == bool
        assert set(r.info) >= {"outcome", "hit", "landing_error_m"}
        for v in r.info.values():
            assert v.shape == (n,)
        # An env that is still running has no outcome; one that is done has one.
        assert np.array_equal(r.done, r.info["outcome"] != RUNNING)


@pytest.mark.parametrize(
    ("players", "obs_size", "action_size"),
    # Per player: body, ball (9), opponent's root and paddle (3 + 3); the smaller row is zero-padded.
    [((FLOAT, FLOAT), 9 + 9 + 6, 13), ((HUMAN, FLOAT), 84 + 9 + 6, 31), ((HUMAN, HUMAN), 84 + 9 + 6, 31)],
    ids=["floating-floating", "humanoid-floating", "humanoid-humanoid"],
)
def test_match_vecenv_contract(players: tuple[SideSpec, SideSpec], obs_size: int, action_size: int) -> None:
    n = 2
    env = MatchEnv(n, MatchEnvConfig(players=players), seed=1)
    assert (env.obs_size, env.action_size) == (obs_size, action_size)
    obs = env.reset()
    assert obs.shape == (n, 2, obs_size) and obs.dtype == np.float32 and np.all(np.isfinite(obs))
    for side, spec in enumerate(players):
        if spec.kind == "floating" and obs_size > 24:
            assert np.all(obs[:, side, 24:] == 0.0)  # zero padding past the floating row
    for _ in range(8):
        r = env.step(match_hold(env))
        assert r.obs.shape == (n, 2, obs_size) and r.obs.dtype == np.float32
        assert np.all(np.isfinite(r.obs))
        assert r.reward.shape == (n, 2) and r.done.shape == (n,) and r.done.dtype == bool
        assert r.info["winner"].shape == (n,) and r.info["score"].shape == (n, 2)


def test_match_floating_row_ignores_the_padding_of_its_action() -> None:
    """A floating player beside a humanoid uses the first 13 of its 31 action entries only."""
    runs = []
    for fill in (0.0, 7.5):
        env = MatchEnv(1, MatchEnvConfig(players=(HUMAN, FLOAT)), seed=3)
        obs = []
        for _ in range(5):
            a = match_hold(env)
            a[:, 1, 13:] = fill
            obs.append(env.step(a).obs)
        runs.append(np.array(obs))
    assert np.array_equal(runs[0], runs[1])


def _snapshot(env) -> dict[str, np.ndarray]:
    s = {
        "ball_qpos": env.sim.ball.qpos.copy(),
        "ball_qvel": env.sim.ball.qvel.copy(),
        "ball_time": env.sim.ball.time.copy(),
        "float_pos": env.sim.float_pos.copy(),
        "float_quat": env.sim.float_quat.copy(),
    }
    if env.sim.bodies is not None:
        s["body_qpos"] = env.sim.bodies.qpos.copy()
        s["body_qvel"] = env.sim.bodies.qvel.copy()
    return s


def _run_steps(env, actions: list[np.ndarray]) -> np.ndarray:
    return np.array([env.step(a).obs for a in actions])


@pytest.mark.parametrize("player", [HUMAN, FLOAT], ids=["humanoid", "floating"])
def test_drill_reset_ids_touches_only_those_envs(player: SideSpec) -> None:
    n = 3
    rng = np.random.default_rng(4)
    make = lambda: DrillEnv(n, DrillConfig(player=player), seed=5)  # noqa: E731
    a_env, b_env = make(), make()
    noise = 0.05 * rng.standard_normal((n, a_env.action_size)) if a_env.humanoid else 0.0
    warm = [drill_hold(a_env) + noise] * 6
    _run_steps(a_env, warm)
    _run_steps(b_env, warm)
    before = _snapshot(a_env)
    obs1 = a_env.reset(np.array([1]))
    assert obs1.shape == (1, a_env.obs_size)
    after = _snapshot(a_env)
    for key in before:
        others_before = np.delete(before[key], 1, axis=0)
        others_after = np.delete(after[key], 1, axis=0)
        assert np.array_equal(others_before, others_after, equal_nan=True), key
    # Env 1 holds a freshly launched ball (LaunchSpec's ranges, from the far side toward player 0).
    spec = LaunchSpec()
    x, y, z = a_env.sim.ball.ball_pos[1]
    assert spec.start_depth_m[0] <= x <= spec.start_depth_m[1]
    assert (
        spec.start_y_m[0] <= y <= spec.start_y_m[1] and spec.start_height_m[0] <= z <= spec.start_height_m[1]
    )
    assert a_env.sim.ball.ball_vel[1, 0] < 0
    if a_env.humanoid:
        p = a_env.sim.bodies.world.players[0]
        np.testing.assert_allclose(a_env.sim.bodies.qpos[1, p.joint_qpos], READY_TARGETS, atol=1e-12)
        assert np.all(a_env.sim.bodies.qvel[1] == 0.0)
    # The other envs go on exactly as in a twin that was not reset.
    later = [drill_hold(a_env)] * 10
    oa, ob = _run_steps(a_env, later), _run_steps(b_env, later)
    assert np.array_equal(oa[:, [0, 2]], ob[:, [0, 2]])
    assert not np.array_equal(oa[:, 1], ob[:, 1])


def test_match_reset_ids_touches_only_those_envs() -> None:
    n = 3
    make = lambda: MatchEnv(n, MatchEnvConfig(players=(HUMAN, FLOAT)), seed=2)  # noqa: E731
    a_env, b_env = make(), make()
    hold = [match_hold(a_env)] * 5
    _run_steps(a_env, hold)
    _run_steps(b_env, hold)
    before = _snapshot(a_env)
    events = [len(r.events) for r in a_env.referees]
    obs = a_env.reset([2])
    assert obs.shape == (1, 2, a_env.obs_size)
    after = _snapshot(a_env)
    for key in before:
        assert np.array_equal(before[key][:2], after[key][:2]), key
    assert [len(r.events) for r in a_env.referees[:2]] == events[:2]
    assert a_env.referees[2].events[-1]["kind"] == "serve"
    oa, ob = _run_steps(a_env, hold * 2), _run_steps(b_env, hold * 2)
    assert np.array_equal(oa[:, :2], ob[:, :2])


@pytest.mark.parametrize("player", [HUMAN, FLOAT], ids=["humanoid", "floating"])
def test_drill_rejects_bad_actions(player: SideSpec) -> None:
    n = 2
    env = DrillEnv(n, DrillConfig(player=player), seed=0)
    good = drill_hold(env)
    t0 = env.sim.ball.time.copy()
    with pytest.raises(ValueError, match="shape"):
        env.step(good[:, :-1])
    with pytest.raises(ValueError, match="shape"):
        env.step(good[:1])
    for bad_value in (np.nan, np.inf):
        bad = good.copy()
        bad[1, 4] = bad_value
        with pytest.raises(ValueError, match=r"non-finite value at index \[1, 4\]"):
            env.step(bad)
    if player.kind == "floating":
        bad = good.copy()
        bad[0, 3:7] = 0.0
        with pytest.raises(ValueError, match="quaternion"):
            env.step(bad)
    assert np.array_equal(env.sim.ball.time, t0)  # nothing was stepped
    env.step(good)


def test_match_rejects_bad_actions() -> None:
    env = MatchEnv(2, MatchEnvConfig(players=(HUMAN, FLOAT)), seed=0)
    good = match_hold(env)
    with pytest.raises(ValueError, match="shape"):
        env.step(good[:, 0])
    with pytest.raises(ValueError, match="shape"):
        env.step(good[..., :13])
    bad = good.copy()
    bad[0, 1, 2] = np.nan
    with pytest.raises(ValueError, match=r"non-finite value at index \[0, 1, 2\]"):
        env.step(bad)
    bad = good.copy()
    bad[1, 1, 3:7] = 0.0
    with pytest.raises(ValueError, match="quaternion"):
        env.step(bad)


@pytest.mark.parametrize("make", [lambda: DrillEnv(3, DrillConfig(player=FLOAT)), lambda: MatchEnv(3)])
def test_reset_rejects_bad_ids(make) -> None:
    env = make()
    for bad in ([3], [-1], [0, 5]):
        with pytest.raises(ValueError, match=r"env ids must be in \[0, 3\)"):
            env.reset(np.array(bad))
    # A boolean mask (say `done`) is not a list of ids: it would silently reset envs 0 and 1.
    with pytest.raises(ValueError, match="integer"):
        env.reset(np.array([False, False, True]))
    with pytest.raises(ValueError, match="integer"):
        env.reset(np.array([1.5]))
    with pytest.raises(ValueError, match="unique"):
        env.reset([1, 1])
    assert env.reset([]).shape[0] == 0
    assert env.reset(np.array([2, 0])).shape[0] == 2


# ---- determinism and faithful batching ----------------------------------------------------------------


def _drill_rollout(player: SideSpec, seed: int, nthread: int, steps: int = 50, n: int = 3) -> tuple:
    env = DrillEnv(n, DrillConfig(player=player), seed=seed, nthread=nthread)
    rng = np.random.default_rng(11)  # the same actions for every run
    obs, rew, done = [env.reset()], [], []
    for _ in range(steps):
        a = drill_hold(env)
        if env.humanoid:
            a = a + 0.3 * rng.standard_normal(a.shape)
        else:
            a[:, 0:3] += 0.05 * rng.standard_normal((n, 3))
        r = env.step(a)
        obs.append(r.obs)
        rew.append(r.reward)
        done.append(r.done)
    return np.array(obs), np.array(rew), np.array(done)


@pytest.mark.parametrize("player", [HUMAN, FLOAT], ids=["humanoid", "floating"])
def test_drill_is_deterministic_across_runs_and_thread_counts(player: SideSpec) -> None:
    a = _drill_rollout(player, seed=7, nthread=1)
    b = _drill_rollout(player, seed=7, nthread=1)
    c = _drill_rollout(player, seed=7, nthread=2)
    for x, y, z in zip(a, b, c, strict=True):
        assert np.array_equal(x, y)
        # MuJoCo's batch gives every simulation its own state: the thread count changes nothing.
        assert np.array_equal(x, z)
    other = _drill_rollout(player, seed=8, nthread=1)
    assert not np.array_equal(a[0], other[0])


def _teacher_drill(n: int, seed: int, nthread: int, steps: int, config: DrillConfig | None = None):
    """Floating drill played by FloatingPaddlePlayer teachers: (env, obs, reward, done, info) per step."""
    config = config or DrillConfig(player=FLOAT, control_hz=120.0)
    env = DrillEnv(n, config, seed=seed, nthread=nthread)
    planner = RacketPlanner(config.physics)
    teachers = [FloatingPaddlePlayer(0, planner) for _ in range(n)]

    def plan(i: int) -> None:
        ball = env.sim.ball
        state = BallState(
            float(ball.time[i]), tuple(ball.ball_pos[i]), tuple(ball.ball_vel[i]), tuple(ball.ball_spin()[i])
        )
        teachers[i].reset()
        teachers[i].plan_and_follow(state, tuple(env.target_xy[i]), bounced=False)

    for i in range(n):
        plan(i)
    for _ in range(steps):
        a = np.zeros((n, 13))
        for i in range(n):
            c = teachers[i].command(float(env.sim.ball.time[i]))
            a[i] = (*c.pos, *c.quat, *c.vel, *c.angvel)
        r = env.step(a)
        yield env, r
        for i in np.nonzero(r.done)[0]:
            plan(i)


def test_drill_with_contacts_is_deterministic_across_thread_counts() -> None:
    runs = []
    for nthread in (1, 2, 1):
        rows = [(r.obs, r.reward, r.done) for _, r in _teacher_drill(3, 4, nthread, steps=150)]
        runs.append([np.array(x) for x in zip(*rows, strict=True)])
    assert runs[0][1].sum() > 0  # paddle hits happened
    for x, y, z in zip(*runs, strict=True):
        assert np.array_equal(x, y) and np.array_equal(x, z)


@pytest.mark.parametrize("player", [HUMAN, FLOAT], ids=["humanoid", "floating"])
def test_env_zero_of_a_batch_is_the_single_env(player: SideSpec) -> None:
    """Per-env random streams come from (seed, index): env 0 of 4 replays a 1-env drill of the same seed."""
    single = DrillEnv(1, DrillConfig(player=player), seed=9)
    batch = DrillEnv(4, DrillConfig(player=player), seed=9)
    rng = np.random.default_rng(2)
    for _ in range(40):
        a = drill_hold(batch)
        if batch.humanoid:
            a = a + 0.2 * rng.standard_normal(a.shape)  # the other envs do something else
        else:
            a[1:, 0:3] += 0.1 * rng.standard_normal((3, 3))
        rs, rb = single.step(a[:1]), batch.step(a)
        assert np.array_equal(rs.obs[0], rb.obs[0])
        assert rs.reward[0] == rb.reward[0] and rs.done[0] == rb.done[0]


def test_ball_flight_in_a_batch_matches_one_env_and_rk4() -> None:
    """Free flights (paddles parked, nothing in reach): env 2 of 5 = a 1-env world = RK4 within 1 cm."""
    n, steps, block = 5, 120, 5  # 0.5 s in blocks of 5 substeps (one body step)
    rng = np.random.default_rng(3)
    # Behind player 0's end line, moving away from the table and up: no table, net or floor in 0.5 s.
    pos = np.column_stack([rng.uniform(-2.6, -2.0, n), rng.uniform(-0.5, 0.5, n), rng.uniform(1.1, 1.4, n)])
    vel = np.column_stack([rng.uniform(-6, -2, n), rng.uniform(-1, 1, n), rng.uniform(1, 3, n)])
    spin = rng.uniform(-150, 150, (n, 3))
    world = BallWorld(n, n_paddles=2)
    world.set_ball(np.arange(n), pos, vel, spin)
    one = BallWorld(1, n_paddles=2)
    one.set_ball([0], pos[2], vel[2], spin[2])
    traj, traj1 = [world.ball_pos.copy()], [one.ball_pos.copy()]
    for _ in range(steps // block):
        for w in (world, one):
            c = w.advance(block)
            assert len(c.env) == 0
        traj.append(world.ball_pos.copy())
        traj1.append(one.ball_pos.copy())
    traj, traj1 = np.array(traj), np.array(traj1)
    assert np.array_equal(traj[:, 2], traj1[:, 0])
    ref = rk4_flight(pos, vel, spin, steps // block, block * world.dt_s, substeps=10)
    err = np.linalg.norm(traj - ref[:, :, 0:3], axis=-1)
    assert err.max() < 0.01, err.max()


# ---- paddle sync between the body world, the floating commands and the ball world ------------------


def _record_advances(sim: ArenaSim) -> list[dict[str, np.ndarray]]:
    """Wrap the ball world's advance: the state of both worlds at the start of every ball block."""
    records: list[dict[str, np.ndarray]] = []
    advance = sim.ball.advance

    def wrapped(n_substeps: int):
        rec = {
            "ball_time": sim.ball.time.copy(),
            "ball_qpos": sim.ball.qpos.copy(),
            "ball_qvel": sim.ball.qvel.copy(),
        }
        if sim.bodies is not None:
            rec["body_time"] = sim.bodies.batch.bind("time").copy()
            rec["body_qpos"] = sim.bodies.qpos.copy()
            rec["body_qvel"] = sim.bodies.qvel.copy()
        records.append(rec)
        return advance(n_substeps)

    sim.ball.advance = wrapped
    return records


def test_floating_paddle_moves_along_its_commanded_velocity() -> None:
    control_hz, k = 60.0, 5  # 4 body steps per control step
    dt = 1.0 / control_hz
    sim = ArenaSim(2, [FLOAT], control_hz=control_hz)
    records = _record_advances(sim)
    p0 = np.array([[-1.6, 0.1, 1.0], [-1.5, -0.2, 0.9]])
    v = np.array([[2.0, -1.0, 0.5], [0.0, 3.0, -1.5]])
    omega = np.array([[0.0, 0.0, 4.0], [0.0, 0.0, 0.0]])  # env 0 turns about world z at 4 rad/s
    cmd = np.zeros((2, 13))
    cmd[:, 0:3], cmd[:, 3:7], cmd[:, 7:10], cmd[:, 10:13] = p0, (1.0, 0.0, 0.0, 0.0), v, omega
    sim.set_floating(0, cmd)
    for _ in range(k):
        sim.step()
    pos, quat, vel, angvel = sim.paddle_states()
    np.testing.assert_allclose(pos[:, 0], p0 + v * k * dt, atol=1e-12)
    np.testing.assert_allclose(vel[:, 0], v, atol=0)
    angle = 4.0 * k * dt  # about +z from the identity
    np.testing.assert_allclose(quat[0, 0], (math.cos(angle / 2), 0, 0, math.sin(angle / 2)), atol=1e-12)
    np.testing.assert_allclose(quat[1, 0], (1, 0, 0, 0), atol=0)
    # The ball world got the paddle at the start of every block: time j dt_body, place p0 + v j dt_body.
    assert len(records) == 4 * k
    for j, rec in enumerate(records):
        np.testing.assert_allclose(rec["ball_time"], j * BODY_DT_S, atol=1e-12)
        np.testing.assert_allclose(rec["ball_qpos"][:, 7:10], p0 + v * j * BODY_DT_S, atol=1e-12)
        np.testing.assert_allclose(rec["ball_qvel"][:, 6:9], v, atol=1e-12)
        turned = 4.0 * j * BODY_DT_S
        np.testing.assert_allclose(
            rec["ball_qpos"][0, 10:14], (math.cos(turned / 2), 0, 0, math.sin(turned / 2)), atol=1e-12
        )
        # Angular velocity in the paddle frame: a turn about z keeps z, so it stays (0, 0, 4).
        np.testing.assert_allclose(rec["ball_qvel"][0, 9:12], omega[0], atol=1e-12)
    # After the last block the ball world's paddle has coasted to where the command says it is now. A
    # free body spun about its frame origin drifts off it: its centre of mass (2.4 cm from the blade
    # centre, toward the handle) goes straight, so the origin lags by w^2 r h^2 / 2 = 16 * 0.024 *
    # (1/240)^2 / 2 = 3.4 micron in one body step (air drag adds < 1 micron); it is re-set every block.
    np.testing.assert_allclose(sim.ball.qpos[1, 7:10], p0[1] + v[1] * k * dt, atol=1e-6)
    np.testing.assert_allclose(sim.ball.qpos[0, 7:10], p0[0] + v[0] * k * dt, atol=1e-5)


def test_humanoid_paddle_velocity_is_the_site_velocity() -> None:
    """BodyBatch.paddles() against the site's motion over one 240 Hz body step.

    The body world integrates hinge angles semi-implicitly, q1 = q0 + h qdot1, so the site's forward
    difference (x(q1) - x(q0)) / h is the mean site velocity along that straight joint-space path at
    constant qdot1, while paddles() reports the end velocity J(q1) qdot1. Their difference is
    (1/h) * integral of s * a_c(s) ds ~ (h/2) |a_c|, with a_c the site's acceleration at constant
    joint velocity, which we evaluate independently as a second difference of x(q1 - s h qdot1).
    We allow 1.25 times that bound; a velocity one body step late misses it by about 2x.
    """
    sim = ArenaSim(1, [HUMAN], control_hz=240.0)  # one body step per control step
    sim.bodies.reset_ready(np.array([0]))
    kin = Kinematics(sim)
    model, h = sim.bodies.model, BODY_DT_S
    prev_x, _ = kin.site_pose(sim.bodies.qpos[0])
    prev_v = sim.bodies.paddles().vel[0, 0]
    speeds, late_fails = [], 0
    for k in range(60):
        sim.set_humanoid_targets(0, swing_targets(k, h))
        sim.step()
        q, qd = sim.bodies.qpos[0].copy(), sim.bodies.qvel[0].copy()
        ps = sim.bodies.paddles()
        vel, angvel = ps.vel[0, 0], ps.angvel[0, 0]
        # Exactly MuJoCo's site velocity of this state, world frame (independent MjData).
        jv, jw = kin.site_velocity(q, qd)
        np.testing.assert_allclose(vel, jv, atol=1e-9)
        np.testing.assert_allclose(angvel, jw, atol=1e-9)
        x, _ = kin.site_pose(q)
        back1, back2 = q.copy(), q.copy()
        mujoco.mj_integratePos(model, back1, qd, -h)
        mujoco.mj_integratePos(model, back2, qd, -2 * h)
        a_c = np.linalg.norm(x - 2 * kin.site_pose(back1)[0] + kin.site_pose(back2)[0]) / h**2
        fd = (x - prev_x) / h
        tol = 1.25 * (h / 2) * a_c + 1e-6
        assert np.linalg.norm(fd - vel) <= tol, (k, np.linalg.norm(fd - vel), tol)
        late_fails += np.linalg.norm(fd - prev_v) > tol
        speeds.append(np.linalg.norm(vel))
        prev_x, prev_v = x, vel
    assert max(speeds) > 1.0  # the check ran on a moving hand
    assert late_fails > 10  # and it would have caught a one-step lag


def test_ball_world_paddle_is_the_hand_at_the_start_of_each_block() -> None:
    sim = ArenaSim(2, [HUMAN], control_hz=30.0)
    sim.bodies.reset_ready(np.arange(2))
    records = _record_advances(sim)
    kin = Kinematics(sim)
    for k in range(6):
        targets = swing_targets(k, 1 / 30.0, n=2)
        targets[1] = READY_TARGETS  # env 1 holds still
        sim.set_humanoid_targets(0, targets)
        sim.step()
    assert len(records) == 6 * 8
    moved = 0
    for j, rec in enumerate(records):
        # Same instant in both worlds: neither lags nor leads by a body step.
        np.testing.assert_allclose(rec["ball_time"], j * BODY_DT_S, atol=1e-9)
        np.testing.assert_allclose(rec["body_time"], j * BODY_DT_S, atol=1e-9)
        for i in range(2):
            pos, rot = kin.site_pose(rec["body_qpos"][i])
            v, w = kin.site_velocity(rec["body_qpos"][i], rec["body_qvel"][i])
            np.testing.assert_allclose(rec["ball_qpos"][i, 7:10], pos, atol=1e-9)
            np.testing.assert_allclose(mat_of_quat(rec["ball_qpos"][i, 10:14]), rot, atol=1e-9)
            np.testing.assert_allclose(rec["ball_qvel"][i, 6:9], v, atol=1e-9)
            # The free joint holds angular velocity in the paddle's own frame.
            np.testing.assert_allclose(rec["ball_qvel"][i, 9:12], rot.T @ w, atol=1e-9)
        if j > 0:
            prev, _ = kin.site_pose(records[j - 1]["body_qpos"][0])
            moved += np.linalg.norm(prev - rec["ball_qpos"][0, 7:10]) > 2e-3
    assert moved > 10  # the hand moved > 2 mm per body step: a one-step lag would have shown


# ---- observations --------------------------------------------------------------------------------------


def _mirror(v: np.ndarray) -> np.ndarray:
    """The half-turn about the table's vertical axis, which swaps the two sides: (x, y, z) -> (-x, -y, z)."""
    return np.asarray(v) * np.array([-1.0, -1.0, 1.0])


@pytest.mark.parametrize("players", [(FLOAT, FLOAT), (HUMAN, HUMAN)], ids=["floating", "humanoid"])
def test_match_observation_is_the_same_for_the_mirrored_state(players) -> None:
    """Env 1 holds the half-turned ball of env 0; both players identical and symmetric: obs[0, p] = obs[1, 1 - p]."""
    env = MatchEnv(2, MatchEnvConfig(players=players), seed=0)
    pos, vel, spin = np.array([-0.8, 0.3, 1.1]), np.array([-3.0, 1.0, 2.0]), np.array([10.0, -40.0, 5.0])
    env.sim.ball.set_ball([0], pos, vel, spin)
    env.sim.ball.set_ball([1], _mirror(pos), _mirror(vel), _mirror(spin))  # spin is an axial vector: same map
    r = env.step(match_hold(env))
    assert not r.done.any()
    np.testing.assert_allclose(r.obs[0, 0], r.obs[1, 1], atol=1e-5)
    np.testing.assert_allclose(r.obs[0, 1], r.obs[1, 0], atol=1e-5)
    assert np.abs(r.obs[0, 0] - r.obs[0, 1]).max() > 0.1  # the two players do see different things


def test_floating_match_observation_by_hand() -> None:
    env = MatchEnv(2, MatchEnvConfig(players=(FLOAT, FLOAT)), seed=4)
    obs = env.reset().astype(float)
    ball = env.sim.ball.ball_pos.copy()
    for i in range(2):
        bx, by, bz = ball[i]
        # The toss: behind the server's (player 0's) end line, thrown straight up.
        assert bx == pytest.approx(-TOSS_X) and bz == pytest.approx(TOSS_Z)
        for side in range(2):
            sign = -1.0 if side == 0 else 1.0
            heading = rot_z(0.0 if side == 0 else math.pi).T  # world -> heading frame
            root = np.array([sign * READY_X, 0.0, READY_Z])
            other = np.array([-sign * READY_X, 0.0, READY_Z])
            # Body: paddle at its ready point, still, face toward the opponent (heading +x).
            expect_body = [0, 0, 0, 1, 0, 0, 0, 0, 0]
            expect_ball = np.concatenate(
                [heading @ (0, 0, TOSS_VZ), heading @ (ball[i] - root), heading @ (ball[i] - root)]
            )
            expect_opp = np.concatenate([heading @ (other - root), heading @ (other - root)])
            np.testing.assert_allclose(obs[i, side, 0:9], expect_body, atol=1e-6)
            np.testing.assert_allclose(obs[i, side, 9:18], expect_ball, atol=1e-5)
            np.testing.assert_allclose(obs[i, side, 18:24], expect_opp, atol=1e-5)
        # Written out for player 1 (heading pi): ball - root = (bx - 1.72, by, bz - 0.98) turned by -pi.
        np.testing.assert_allclose(obs[i, 1, 12:15], (READY_X - bx, -by, bz - READY_Z), atol=1e-5)
        np.testing.assert_allclose(obs[i, 1, 18:21], (2 * READY_X, 0, 0), atol=1e-5)


def test_humanoid_drill_observation_by_hand() -> None:
    env = DrillEnv(2, DrillConfig(player=HUMAN), seed=6)
    obs = env.reset().astype(float)
    sim = env.sim
    kin = Kinematics(sim)
    cfg = env.config
    p = sim.bodies.world.players[0]
    for i in range(2):
        q = sim.bodies.qpos[i]
        pelvis = q[p.root_qpos][0:3]
        site, _ = kin.site_pose(q)
        ball, bvel = sim.ball.ball_pos[i], sim.ball.ball_vel[i]
        tx, ty = env.target_xy[i]
        assert cfg.target_depth_m[0] <= tx <= cfg.target_depth_m[1]
        assert cfg.target_y_m[0] <= ty <= cfg.target_y_m[1]
        # The ready stance faces +x with the pelvis pitched 15 degrees forward: the heading is the world.
        pitch = math.radians(15.0)
        assert obs[i, 0] == pytest.approx(pelvis[2], abs=1e-6)
        np.testing.assert_allclose(obs[i, 1:4], (math.cos(pitch), 0, -math.sin(pitch)), atol=1e-6)
        np.testing.assert_allclose(obs[i, 4:7], (0, 1, 0), atol=1e-6)
        np.testing.assert_allclose(obs[i, 7:13], 0, atol=1e-9)  # standing still
        np.testing.assert_allclose(obs[i, 13:44], READY_TARGETS, atol=1e-6)
        np.testing.assert_allclose(obs[i, 44:75], 0, atol=1e-9)
        np.testing.assert_allclose(obs[i, 75:78], site - pelvis, atol=1e-6)
        np.testing.assert_allclose(obs[i, 84:87], bvel, atol=1e-5)
        np.testing.assert_allclose(obs[i, 87:90], ball - pelvis, atol=1e-6)
        np.testing.assert_allclose(obs[i, 90:93], ball - site, atol=1e-6)
        np.testing.assert_allclose(obs[i, 93:96], ball - (tx, ty, TARGET_Z), atol=1e-6)


def test_floating_drill_observation_by_hand() -> None:
    env = DrillEnv(1, DrillConfig(player=FLOAT), seed=2)
    obs = env.reset()[0].astype(float)
    root = np.array([-READY_X, 0.0, READY_Z])
    ball, bvel = env.sim.ball.ball_pos[0], env.sim.ball.ball_vel[0]
    tx, ty = env.target_xy[0]
    np.testing.assert_allclose(obs[0:9], [0, 0, 0, 1, 0, 0, 0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(obs[9:12], bvel, atol=1e-5)
    np.testing.assert_allclose(obs[12:15], ball - root, atol=1e-6)
    np.testing.assert_allclose(obs[15:18], ball - root, atol=1e-6)
    np.testing.assert_allclose(obs[18:21], ball - (tx, ty, TARGET_Z), atol=1e-6)
    # A paddle commanded 10 cm forward, moving at 1 m/s in +y, turned face-up.
    cmd = hold_command(0, 1)
    cmd[0, 0] += 0.1
    cmd[0, 3:7] = (1.0, 0.0, 0.0, 0.0)
    cmd[0, 7:10] = (0.0, 1.0, 0.0)
    obs = env.step(cmd).obs[0].astype(float)
    dt = env.sim.control_dt_s
    np.testing.assert_allclose(obs[0:9], [0.1, dt, 0, 0, 0, 1, 0, 1, 0], atol=1e-6)


# ---- drill rewards with the racket planner as a teacher -----------------------------------------------


def test_drill_rewards_with_a_floating_teacher() -> None:
    hit_reward, landing_reward, sigma = 0.3, 2.0, 0.2
    config = DrillConfig(
        player=FLOAT,
        control_hz=120.0,
        hit_reward=hit_reward,
        landing_reward=landing_reward,
        landing_sigma_m=sigma,
    )
    n, n_balls = 6, 30
    balls = []  # (outcome, landing error, summed reward, hit steps)
    total = np.zeros(n)
    hit_steps = np.zeros(n, int)
    was_hit = np.zeros(n, bool)
    for _, r in _teacher_drill(n, seed=3, nthread=1, steps=3000, config=config):
        for i in range(n):
            total[i] += r.reward[i]
            if r.info["hit"][i] and not was_hit[i]:
                hit_steps[i] += 1
                # The hit step pays the hit reward (and the landing one only if it also landed then).
                extra = 0.0
                if r.info["outcome"][i] == LANDED:
                    extra = landing_reward * math.exp(-(r.info["landing_error_m"][i] ** 2) / (2 * sigma**2))
                assert r.reward[i] == pytest.approx(hit_reward + extra, abs=1e-12)
            was_hit[i] = r.info["hit"][i]
            if r.done[i]:
                balls.append(
                    (int(r.info["outcome"][i]), float(r.info["landing_error_m"][i]), total[i], hit_steps[i])
                )
                total[i], hit_steps[i], was_hit[i] = 0.0, 0, False
        if len(balls) >= n_balls:
            break
    assert len(balls) >= n_balls
    landed = 0
    errors = []
    for outcome, d, reward, hits in balls[:n_balls]:
        assert hits <= 1  # the hit reward is paid once per ball, however often the paddle touches it
        if outcome == LANDED:
            assert hits == 1
            landed += 1
            errors.append(d)
            assert reward == pytest.approx(
                hit_reward + landing_reward * math.exp(-(d**2) / (2 * sigma**2)), abs=1e-12
            )
        else:
            assert math.isnan(d)
            assert reward == pytest.approx(hit_reward * hits, abs=1e-12)
    assert landed >= 0.8 * n_balls, [b[0] for b in balls]
    # The teacher aims at the env's target: returns land near it.
    assert np.median(errors) < 0.1, errors


def test_drill_pays_the_hit_reward_once_for_a_ball_bouncing_on_the_paddle() -> None:
    """A ball dropped 5 cm onto a still, face-up paddle bounces on it again and again: one hit reward."""
    config = DrillConfig(player=FLOAT, hit_reward=0.7, max_ball_s=1.0)
    env = DrillEnv(1, config, seed=0)
    cmd = hold_command(0, 1)
    cmd[0, 3:7] = (1.0, 0.0, 0.0, 0.0)  # face up
    blade_top = READY_Z + 0.0052  # blade half thickness (dimensions.PADDLE)
    env.sim.ball.set_ball([0], (-READY_X, 0.0, blade_top + 0.02 + 0.05), (0.0, 0.0, 0.0))
    total, rebounds, prev_vz = 0.0, 0, 0.0
    for _ in range(60):
        r = env.step(cmd)
        total += r.reward[0]
        if r.done[0]:
            break
        vz = float(r.obs[0, 11])  # ball velocity, heading frame = world for player 0
        rebounds += prev_vz < 0 < vz
        prev_vz = vz
    assert r.done[0] and r.info["hit"][0]
    # Free fall from 5 cm: 0.10 s down, rebounds every ~0.2 s with e = 0.85: several in the 1 s allowed.
    assert rebounds >= 3
    assert total == pytest.approx(0.7, abs=1e-12)


# ---- the match: points, rewards, scores, serve order, misses, divergence ------------------------------


def _server_by_ittf(points_played: int, first_server: int = 0) -> int:
    """ITTF 2.13.3: the serve passes after every 2 points, and after every point from 10-10."""
    if points_played < 20:
        turns = points_played // 2
    else:
        turns = 10 + (points_played - 20)
    return first_server if turns % 2 == 0 else 1 - first_server


def _toss_floor_time_s() -> float:
    """When the tossed ball (from 0.90 m up at 2.4 m/s) touches the floor (centre 2 cm up), by RK4."""
    h = 1e-4
    states = rk4_flight(np.array([0.0, 0.0, TOSS_Z]), np.array([0.0, 0.0, TOSS_VZ]), np.zeros(3), 12000, h, 1)
    z = states[:, 0, 2]
    k = int(np.nonzero(z <= 0.02)[0][0])
    return (k - 1 + (z[k - 1] - 0.02) / (z[k - 1] - z[k])) * h


def test_match_points_scores_and_serve_order_with_passive_players() -> None:
    """Floating players that never strike: every serve is missed, so every point goes to the receiver."""
    n, n_points = 2, 24  # past 10-10, where the serve passes every point
    env = MatchEnv(n, MatchEnvConfig(players=(FLOAT, FLOAT)), seed=1)
    hold = match_hold(env)
    t_floor = _toss_floor_time_s()
    control_dt = 1 / 30.0
    steps_per_point = math.ceil(t_floor / control_dt)
    score = np.zeros((n, 2), int)
    points = 0
    steps_in_point = 0
    server_x = env.sim.ball.ball_pos[:, 0].copy()
    while points < n_points:
        r = env.step(hold)
        steps_in_point += 1
        assert np.all(r.done == r.done[0])  # the same toss in both envs
        if not r.done[0]:
            assert np.all(r.reward == 0)
            continue
        assert steps_in_point == steps_per_point
        steps_in_point = 0
        server = _server_by_ittf(points)
        # The toss was on the server's side (x < 0 for player 0), read from the ball, not the referee.
        assert np.all(np.sign(server_x) == (-1.0 if server == 0 else 1.0)), (points, server_x)
        receiver = 1 - server
        np.testing.assert_array_equal(r.reward.sum(axis=1), 0.0)
        np.testing.assert_array_equal(r.reward[:, receiver], 1.0)
        np.testing.assert_array_equal(r.info["winner"], receiver)
        score[:, receiver] += 1
        np.testing.assert_array_equal(r.info["score"], score)
        for ref in env.referees:
            fault = [e for e in ref.events if e["kind"] == "fault"][-1]
            assert fault["player"] == server and fault["reason"] == "serve_missed"
            floor = [e for e in ref.events if e["kind"] == "floor"][-1]
            serve = [e for e in ref.events if e["kind"] == "serve"][-2]
            assert floor["t"] - serve["t"] == pytest.approx(t_floor, abs=2e-3)
        points += 1
        server_x = env.sim.ball.ball_pos[:, 0].copy()
    assert tuple(score[0]) == (12, 12)


def test_humanoids_that_do_not_strike_lose_their_serves() -> None:
    env = MatchEnv(1, MatchEnvConfig(players=(HUMAN, HUMAN)), seed=5)
    hold = match_hold(env)
    results = []
    for _ in range(3 * 30):
        r = env.step(hold)
        if r.done[0]:
            results.append((r.reward[0].copy(), int(r.info["winner"][0])))
        if len(results) == 3:
            break
    events = env.referees[0].events
    assert not [e for e in events if e["kind"] == "hit"]
    faults = [e for e in events if e["kind"] == "fault"]
    assert [(f["player"], f["reason"]) for f in faults] == [
        (0, "serve_missed"),
        (0, "serve_missed"),
        (1, "serve_missed"),
    ]
    assert [w for _, w in results] == [1, 1, 0]
    for (reward, winner), _ in zip(results, faults, strict=True):
        assert reward[winner] == 1.0 and reward[1 - winner] == -1.0


def test_divergence_voids_only_that_env() -> None:
    n = 3
    make = lambda: MatchEnv(n, MatchEnvConfig(players=(FLOAT, FLOAT)), seed=0)  # noqa: E731
    env, twin = make(), make()
    hold = match_hold(env)
    for _ in range(3):
        env.step(hold)
        twin.step(hold)
    env.sim.ball.qvel[1, 0] = np.nan
    r, rt = env.step(hold), twin.step(hold)
    np.testing.assert_array_equal(r.done, [False, True, False])
    np.testing.assert_array_equal(r.reward, 0.0)
    assert r.info["winner"][1] == -1
    np.testing.assert_array_equal(r.info["score"][1], (0, 0))
    events = env.referees[1].events
    void = [e for e in events if e["kind"] == "void"]
    assert len(void) == 1 and "diverged" in void[0]["reason"]
    assert events[-1]["kind"] == "serve" and events[-1]["player"] == 0  # the point is replayed, same server
    assert np.all(np.isfinite(r.obs))
    np.testing.assert_array_equal(r.obs[[0, 2]], rt.obs[[0, 2]])
    # The others go on as if nothing happened, and env 1 plays its replayed point out.
    for _ in range(30):
        r, rt = env.step(hold), twin.step(hold)
        np.testing.assert_array_equal(r.obs[[0, 2]], rt.obs[[0, 2]])
        np.testing.assert_array_equal(r.reward[[0, 2]], rt.reward[[0, 2]])
    assert [e["reason"] for e in env.referees[1].events if e["kind"] == "point"] == ["serve_missed"]


def test_drill_divergence_ends_only_that_env() -> None:
    make = lambda: DrillEnv(3, DrillConfig(player=FLOAT), seed=0)  # noqa: E731
    env, twin = make(), make()
    hold = drill_hold(env)
    env.sim.ball.qvel[2, 1] = np.nan
    r, rt = env.step(hold), twin.step(hold)
    np.testing.assert_array_equal(r.done, [False, False, True])
    assert np.all(np.isfinite(r.obs))
    np.testing.assert_array_equal(r.obs[:2], rt.obs[:2])
    # A new ball, which flies on; the others go on as in the twin.
    assert np.all(np.isfinite(env.sim.ball.qpos[2, 0:7])) and np.all(np.isfinite(env.sim.ball.qvel[2, 0:6]))
    for _ in range(5):
        r, rt = env.step(hold), twin.step(hold)
        np.testing.assert_array_equal(r.obs[:2], rt.obs[:2])
        assert np.all(np.isfinite(env.sim.ball.qpos[2])) and np.all(np.isfinite(env.sim.ball.qvel[2]))
    assert not r.done[2]


# ---- humanoids standing in the drill ------------------------------------------------------------------


def test_humanoid_drill_holds_the_ready_pose_for_300_steps() -> None:
    env = DrillEnv(2, DrillConfig(player=HUMAN), seed=0)
    p = env.sim.bodies.world.players[0]
    z_ready = env.sim.bodies.qpos[:, p.root_qpos.start + 2].copy()
    hold = drill_hold(env)
    heights, balls = [], 0
    for _ in range(300):
        r = env.step(hold)
        assert not np.any(r.info["outcome"] == FELL)
        z = env.sim.bodies.qpos[:, p.root_qpos.start + 2].copy()
        heights.append(z)
        balls += r.done.sum()
        # A missed ball is not a fall: the body is not put back in the ready pose (drill docstring).
        assert not np.any(z[r.done] == z_ready[r.done])
    heights = np.array(heights)
    assert balls >= 2 * 5  # several balls came and went meanwhile
    # Ready pelvis height ~0.91 m; the stance sags and creeps by about a centimetre (docs/bodies.md).
    assert heights.min() > 0.85 and heights.max() < 0.95, (heights.min(), heights.max())


def test_humanoid_drill_reports_a_fall_and_stands_the_player_up() -> None:
    env = DrillEnv(2, DrillConfig(player=HUMAN), seed=0)
    names = joint_names(PlayerConfig())
    collapse = drill_hold(env)
    for leg in ("right", "left"):
        collapse[0, names.index(f"{leg}_knee")] = 2.7  # knees fully bent, hips flexed: a deep squat
        collapse[0, names.index(f"{leg}_hip_y")] = -2.3
    p = env.sim.bodies.world.players[0]
    for _ in range(30):
        r = env.step(collapse)
        if r.done[0]:
            break
    assert r.done[0] and r.info["outcome"][0] == FELL
    assert r.info["outcome"][1] != FELL
    np.testing.assert_allclose(env.sim.bodies.qpos[0, p.joint_qpos], READY_TARGETS, atol=1e-12)
    assert np.all(env.sim.bodies.qvel[0] == 0.0)
