"""The whole-body controller's player: steps toward a stroke's stance by hand-computed rules, strokes
slowed by a pace, and balls played with the physics it promises at every step (no external wrench,
forces in their friction pyramids, torques in their limits); in a match it serves and plays."""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from sim_backend.settings import WBC_CONTROLLER, MatchSettings, PlayerSpec
from sim_backend.skill.reference import StrokeLibrary
from sim_backend.wbc.aim import turn_between
from sim_backend.wbc.footsteps import StepTiming
from sim_backend.wbc.player import WbcPlayerConfig, WholeBodyPlayer
from sim_backend.wbc.stance import paced_stroke, reach_ends, reach_steps
from sim_backend.world.body_world import READY_KEY, build_body_world
from sim_backend.world.humanoid import PlayerConfig, joint_gains
from sim_backend.world.physics import BallPhysics

MU = 0.8
TIMING = StepTiming(shift_s=0.1, swing_s=0.3, settle_s=0.05, min_move_m=0.05, max_step_m=0.4)


@pytest.fixture(scope="module")
def library() -> StrokeLibrary:
    return StrokeLibrary.load(config=PlayerConfig())


def test_steps_lead_with_the_foot_on_the_side_of_the_move_and_stop_when_time_runs_out() -> None:
    feet = np.array([[-1.68, -0.157, 0.03], [-1.68, 0.157, 0.03]])  # right, left
    goal = feet + [0.0, -0.3, 0.0]  # 0.3 m to the player's right (facing +x)
    steps, end = reach_steps(feet, goal, 0.0, 2.0, 0.0, TIMING)
    assert [s.foot for s in steps] == [0, 1]  # the right foot first
    # Each step: 0.1 s shift of weight, then 0.3 s in the air, the next starting when the last lands.
    assert [(round(s.t_lift_s, 6), round(s.t_land_s, 6)) for s in steps] == [(0.1, 0.4), (0.5, 0.8)]
    assert np.allclose(end, goal)
    # 0.6 s leaves room for one step (0.4 s + 0.05 s settle), and that is the lead foot's.
    steps, end = reach_steps(feet, goal, 0.0, 0.6, 0.0, TIMING)
    assert [s.foot for s in steps] == [0] and np.allclose(end[1], feet[1])


def test_steps_stay_within_what_the_body_was_measured_to_stand() -> None:
    feet = np.array([[-1.68, -0.157, 0.03], [-1.68, 0.157, 0.03]])
    forward = feet + [0.4, 0.0, 0.0]
    _, end = reach_steps(feet, forward, 0.0, 5.0, 0.0, TIMING)
    assert np.allclose(end[:, 0] - feet[:, 0], 0.15)  # forward steps are capped at 0.15 m
    # Facing -x (the far side), "forward" is -x: the same cap, mirrored.
    far = feet * [-1.0, -1.0, 1.0]
    _, end = reach_steps(far, far - [0.4, 0.0, 0.0], 0.0, 5.0, math.pi, TIMING)
    assert np.allclose(end[:, 0] - far[:, 0], -0.15)
    # A goal that crosses the feet keeps the left foot 0.22 m left of the right one.
    crossed = feet.copy()
    crossed[1, 1] = feet[0, 1] - 0.1
    _, end = reach_steps(feet, crossed, 0.0, 5.0, 0.0, TIMING)
    assert end[1, 1] - end[0, 1] == pytest.approx(0.22)


def test_a_long_way_is_a_shuffle_of_several_steps_per_foot_the_later_ones_shifting_weight_sooner() -> None:
    feet = np.array([[-1.68, -0.157, 0.03], [-1.68, 0.157, 0.03]])  # right, left; 0.314 m apart
    goal = feet + [0.0, -0.6, 0.0]  # 0.6 m to the right: more than one side step of 0.35 m
    timing = StepTiming(shift_s=0.28, swing_s=0.27, settle_s=0.05, min_move_m=0.05, max_step_m=0.4,
                        next_shift_s=0.1, steps_per_foot=2)  # fmt: skip
    steps, end = reach_steps(feet, goal, 0.0, 5.0, 0.0, timing)
    # Right 0.35, left 0.35 (the feet 0.314 apart again), then the rest, 0.25 each, in the same order.
    assert [s.foot for s in steps] == [0, 1, 0, 1]
    assert np.allclose([s.end[1] - s.start[1] for s in steps], [-0.35, -0.35, -0.25, -0.25])
    assert np.allclose(end, goal)
    # The first lift after 0.28 s of weight shift, each later one 0.1 s after the last landing.
    lifts = [(0.28, 0.55), (0.65, 0.92), (1.02, 1.29), (1.39, 1.66)]
    assert np.allclose([(s.t_lift_s, s.t_land_s) for s in steps], lifts)
    assert [s.shift_s for s in steps] == [0.28, 0.1, 0.1, 0.1]
    # 1.4 s leaves 1.35 s before the settle: 0.55 + 2 x 0.37 = 1.29 fits three steps, not four.
    steps, end = reach_steps(feet, goal, 0.0, 1.4, 0.0, timing)
    assert [s.foot for s in steps] == [0, 1, 0] and end[0, 1] - end[1, 1] == pytest.approx(-0.564)
    # One round per foot (the default) stops after 0.35 m each, whatever the time.
    _, end = reach_steps(feet, goal, 0.0, 5.0, 0.0, replace(timing, steps_per_foot=1))
    assert np.allclose(end[:, 1] - feet[:, 1], -0.35)


def test_the_stroke_choosers_stances_for_many_goals_at_once_are_reach_steps_ends() -> None:
    """`reach_ends` (all of a ball's candidate stances in one pass) ends the feet where `reach_steps`
    (checked by hand above) does, goal by goal: far and near goals, any time left, both facings, crossed
    feet and ties of the lead."""
    rng = np.random.default_rng(0)
    for yaw in (0.0, math.pi, 0.4):
        feet = np.array([[-1.68, -0.157, 0.03], [-1.68, 0.157, 0.03]])
        if yaw == math.pi:
            feet = feet * [-1.0, -1.0, 1.0]
        goals = feet + np.concatenate([rng.normal(0.0, 0.35, (300, 2, 2)), np.zeros((300, 2, 1))], axis=2)
        goals[:20] = feet + [0.3, 0.0, 0.0]  # straight ahead: both feet equally far along, a tie
        goals[20:40] = feet  # nowhere to go
        done = rng.uniform(-0.2, 1.5, 300)
        shuffle = replace(TIMING, next_shift_s=0.06, steps_per_foot=3)
        for timing in (TIMING, shuffle):
            ends = reach_ends(feet, goals, 0.1, done, yaw, timing)
            for g, t, e in zip(goals, done, ends, strict=True):
                _, want = reach_steps(feet, g, 0.1, t, yaw, timing)
                assert np.allclose(e, want[:, 0:2], atol=1e-12)


def test_a_paced_stroke_is_the_same_path_slower(library) -> None:
    stroke = library.strokes["forehand_drive"][0]
    slow = paced_stroke(stroke, 0.8)
    assert slow.contact_s == pytest.approx(stroke.contact_s / 0.8)
    assert np.allclose(slow.contact_vel, 0.8 * stroke.contact_vel)
    assert np.allclose(slow.contact_pos, stroke.contact_pos)  # the same place
    assert slow.clip.fps == pytest.approx(0.8 * stroke.clip.fps)
    assert np.array_equal(slow.clip.qpos, stroke.clip.qpos)


def test_turn_between_maps_one_unit_vector_onto_another() -> None:
    rng = np.random.default_rng(3)
    for _ in range(5):
        a, b = rng.normal(size=3), rng.normal(size=3)
        a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
        r = turn_between(a, b)
        assert (
            np.allclose(r @ a, b) and np.allclose(r.T @ r, np.eye(3)) and np.linalg.det(r) == pytest.approx(1)
        )


def test_drill_balls_are_played_with_no_external_wrench_forces_in_cones_and_torques_in_limits(
    library,
) -> None:
    from training.drill import run_drill

    logs = []

    def make(group, physics):
        player = WholeBodyPlayer(group.model, group.world.players[0], library, physics, 0, 0.0)
        act = player.act

        def checked(t, data, paddle=None):
            log = act(t, data, paddle)
            logs.append(log)
            return log

        player.act = checked
        return player

    result = run_drill(PlayerConfig(), make, 3, seed=0, motors=True)
    limits = np.array([g.force_limit_nm for g in joint_gains(PlayerConfig())])
    solved = [g for g in logs if not g.status.startswith("no solution")]
    assert len(solved) == len(logs) > 200
    for log in solved:
        sol = log.solution
        assert np.max(np.abs(sol.root_residual)) < 1e-6  # the feet are all that push the body
        f = sol.forces
        assert np.all(f[:, 2] >= -1e-6) and np.all(
            np.hypot(f[:, 0], f[:, 1]) <= MU * f[:, 2] + 1e-6
        )  # (solver tolerance, N)
        assert np.all(np.abs(sol.tau) <= limits + 1e-9)
    # The first ball (a forehand drive command) is returned onto the far half, by the rules' measure.
    first = result.strokes[0]
    assert first.hit and first.good and first.landing_xy[0] > 0


def _ready_player(library):
    """A whole-body player standing in the ready keyframe of a one-body world: (player, its data)."""
    world = build_body_world([PlayerConfig()], motors=[True])
    m, p = world.model, world.players[0]
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(READY_KEY).id)
    player = WholeBodyPlayer(m, p, library, BallPhysics(), 0, 0.0)
    player.reset(0.0, d)
    return player, d


def test_a_non_finite_state_is_held_without_a_solve(library) -> None:
    player, d = _ready_player(library)
    d.qvel[3] = np.nan
    log = player.act(0.0, d)
    assert log.status.startswith("no solution") and np.all(d.ctrl[player.p.actuator_ids] == 0.0)
    assert any("no solution" in e for e in player.events)


def test_a_match_on_the_whole_body_controller_serves_and_plays() -> None:
    from sim_backend.match.loop import simulate

    with pytest.raises(Exception, match="controller"):
        PlayerSpec(kind="humanoid", controller=3).validate("p")
    spec = PlayerSpec(kind="humanoid", controller=WBC_CONTROLLER)
    spec.validate("p")
    rec = simulate(MatchSettings(mode="rally", points=1, seed=11, players=(spec, PlayerSpec())))
    kinds = [e["kind"] for e in rec.events]
    assert "serve" in kinds
    # The humanoid (player 0) serves: its paddle touches the ball, which then bounces on its own court.
    hits = [e for e in rec.events if e["kind"] == "hit"]
    assert hits and hits[0].get("player") == 0
    ended = [e for e in rec.events if e["kind"] in ("point", "void")]
    assert ended and all(e["kind"] == "point" or e["reason"].startswith("fall") for e in ended)


def test_a_fast_drive_aimed_short_keeps_its_face_near_the_clip_and_lands_on_the_far_half() -> None:
    """A forehand drive's swing (6.1 m/s, 38 degrees up: the clip at 0.7 of its pace; a drill ball met
    16 cm above the table, behind the end line) sends the ball deep: landing it 0.59 m beyond the net
    takes a glancing face turned ~75 degrees from the clip's, the turn the body fell over. The search
    trades that for a face within 40 degrees that lands on the far half, deeper: checked here by flying
    the struck ball with the predictor (table bounces, net crossing), not the search's landing estimate."""
    from sim_backend.ballistics.flight import BallState, predict
    from sim_backend.ballistics.planner import RacketPlanner
    from sim_backend.ballistics.racket import hit
    from sim_backend.wbc.aim import face_for_stroke
    from sim_backend.world.dimensions import TABLE

    physics = BallPhysics()
    at = BallState(0.0, (-1.44, -0.48, 0.93), (-3.97, -0.29, 1.40), (6.0, -98.0, 18.0))
    swing = 0.7 * np.array([5.82, 3.63, 5.41])
    toward = np.array([0.88, 0.32, -0.35])
    toward /= np.linalg.norm(toward)
    n, miss = face_for_stroke(RacketPlanner(physics), at, swing, (0.59, 0.45), toward, [])
    assert math.isfinite(miss)
    assert math.degrees(math.acos(abs(float(n @ toward)))) <= 40.0
    imp = hit(at.vel, at.spin, tuple(n), tuple(swing), physics.paddle_restitution, physics.paddle_friction)
    flight = predict(
        BallState(0.0, at.pos, imp.vel_out, imp.spin_out), physics, duration_s=2.0, max_bounces=1
    )
    assert flight.net_clearance_m is not None and flight.net_clearance_m > 0.0
    (bounce,) = flight.bounces
    x, y = bounce.state.pos[:2]
    assert bounce.side == 1 and 0.0 < x < TABLE.length_m / 2 and abs(y) < TABLE.width_m / 2


def test_a_commanded_stroke_whose_face_cannot_land_the_ball_gives_way_to_another_skill(
    library, monkeypatch
) -> None:
    """Where no face of the commanded skill's stroke lands the ball (made so here: its face search
    reports an infinite miss), the player plays the stroke the chooser picks for the feet instead, and
    says so. Checked first: the chooser plays the commanded skill for this ball when asked to, and picks
    another one left to itself."""
    import sim_backend.wbc.player as wbc_player
    from sim_backend.ballistics.flight import BallState
    from sim_backend.ballistics.launcher import BallLauncher, LaunchSpec

    player, d = _ready_player(library)
    shot = BallLauncher(0, LaunchSpec(), BallPhysics()).sample(np.random.default_rng(0))
    ball = BallState(0.0, shot.pos, shot.vel, shot.spin)
    states = player.control.strikable(ball, player.side, False)
    feet, t_free = player._planted_feet(0.0, d)
    commanded = "backhand_push"

    def chosen(skill):
        return player.chooser.choose(states, 0.0, player.facing_yaw, feet, t_free, (0.8, 0.0), skill,
                                     player.lateral_sign, player.body_xy(d))  # fmt: skip

    own = chosen(None)
    assert chosen(commanded).choice.skill == commanded and own.choice.skill != commanded

    aiming = {}
    real_face, real_play = wbc_player.face_for_stroke, player._play

    def face(*args, **kwargs):
        n, miss = real_face(*args, **kwargs)
        return (n, math.inf) if aiming["skill"] == commanded else (n, miss)

    def play(choice, *args, **kwargs):
        aiming["skill"] = choice.skill
        return real_play(choice, *args, **kwargs)

    monkeypatch.setattr(wbc_player, "face_for_stroke", face)
    player._play = play
    assert player.plan(ball, False, (0.8, 0.0), commanded, 0.0, d)
    seg = player.segment
    assert seg.choice.skill == own.choice.skill and math.isfinite(seg.aim_miss_m)
    assert any(f"instead of the {commanded}" in e for e in player.events)
    assert player.played_skill() == (
        own.choice.skill,
        "no face of the backhand push chosen first lands the ball",
    )


def test_a_commanded_skill_whose_stance_the_feet_cannot_reach_says_how_far_it_was(library) -> None:
    """The first drill ball (of seeds 0, 1, ...) for which some skill's best stance is further than the
    chooser lets the arm reach: asked for that skill, the player plays another and names that distance."""
    from sim_backend.ballistics.flight import BallState
    from sim_backend.ballistics.launcher import BallLauncher, LaunchSpec
    from sim_backend.skill.catalog import SKILLS

    player, d = _ready_player(library)
    feet, t_free = player._planted_feet(0.0, d)
    found = None
    for seed in range(10):
        shot = BallLauncher(0, LaunchSpec(), BallPhysics()).sample(np.random.default_rng(seed))
        ball = BallState(0.0, shot.pos, shot.vel, shot.spin)
        states = player.control.strikable(ball, player.side, False)
        for skill in SKILLS:
            best = player.chooser._best(states, 0.0, player.facing_yaw, feet, t_free, skill, player.lateral_sign,
                                        player.body_xy(d))  # fmt: skip
            if best is not None and best.residual_m > player.chooser.costs.max_residual_m:
                found = (ball, skill, best.residual_m)
                break
        if found:
            break
    assert found is not None
    ball, commanded, residual = found
    assert player.plan(ball, False, (0.8, 0.0), commanded, 0.0, d)
    played, why = player.played_skill()
    assert played != commanded
    assert (
        why
        == f"the {commanded.replace('_', ' ')}'s stance was {residual:.2f} m beyond where the feet could step in time"
    )
    # Asked for the skill it plays, it says nothing.
    player.reset(0.0, d)
    assert player.plan(ball, False, (0.8, 0.0), played, 0.0, d)
    assert player.played_skill() == (played, None)


def _play_one_ball(player_config: dict, shot_index: int, skill: str, target=(0.8, 0.0)):
    """One training-launcher ball (the `shot_index`-th of seed 0) played from the ready stance in the
    drill's worlds: (the segment the player planned, the drill's record of the ball, the player)."""
    from dataclasses import replace

    from sim_backend.ballistics.flight import BallState
    from sim_backend.ballistics.launcher import BallLauncher, LaunchSpec
    from sim_backend.players.humanoid import BodyGroup
    from sim_backend.world.ball_world import BallWorld
    from training.drill import StrokeRecord, _play_ball

    physics = BallPhysics()
    rng = np.random.default_rng(0)
    shots = [BallLauncher(0, LaunchSpec(), physics).sample(rng) for _ in range(shot_index + 1)]
    shot = shots[shot_index]
    group = BodyGroup([PlayerConfig()], [0], motors=[True])
    player = WholeBodyPlayer(group.model, group.world.players[0], StrokeLibrary.load(config=PlayerConfig()),
                             physics, 0, 0.0, replace(WbcPlayerConfig(), **player_config))  # fmt: skip
    world = BallWorld(1, n_paddles=1, physics=physics)
    substeps = round(group.dt_s / physics.timestep_s)
    player.reset(0.0, group.data)
    t = 0.0
    world.set_ball([0], shot.pos, shot.vel, np.array([shot.spin]))
    rec = StrokeRecord(
        skill, target, player.plan(BallState(t, shot.pos, shot.vel, shot.spin), False, target, skill, t)
    )
    segment = player.segment
    _play_ball(world, group, player, rec, t, substeps, group.world.players[0])
    return segment, rec, player


def test_a_fast_topspin_ball_no_swing_can_land_is_blocked_back_onto_the_far_half() -> None:
    """A ball met rising (6.2 m/s toward the player, 1 m/s up, 74 rad/s of topspin) by a backhand drive
    swinging 7.2 m/s at 37 degrees up: no face within 50 degrees of the clip's (the limit set here), at any
    pace and for none of the chooser's next strokes, keeps it on the table (without blocks the player gives up aiming it).
    A block (the paddle path in the contact window shrunk to 0.3 of the clip's about the contact point,
    the ball's own speed carrying it back) returns it: judged by the drill's rules (its bounce on the
    far half), not by the face search's estimate."""
    segment, rec, _ = _play_one_ball({"block_scale": 1.0, "face_turn_limit_deg": 50.0}, 24, "backhand_drive")
    assert rec.planned and not math.isfinite(segment.aim_miss_m)  # no swing lands it
    segment, rec, player = _play_one_ball({"face_turn_limit_deg": 50.0}, 24, "backhand_drive")
    assert segment.swing_scale == pytest.approx(0.3) and math.isfinite(segment.aim_miss_m)
    assert rec.hit and not rec.fell and rec.outcome == "returned"
    assert any(e.endswith("; blocked") for e in player.events)


def test_a_stroke_planned_in_a_follow_through_crossfades_from_it(library) -> None:
    from sim_backend.players.humanoid import BodyGroup
    from sim_backend.wbc.segment import Segment

    group = BodyGroup([PlayerConfig()], [0], motors=[True])
    player = WholeBodyPlayer(group.model, group.world.players[0], library, BallPhysics(), 0, 0.0)
    player.reset(0.0, group.data)
    stroke = library.strokes["forehand_drive"][0]
    old = Segment(player.track(stroke), 0.0, 0.0, np.zeros(3), np.zeros(3))
    new = player._ready_segment(0.0, player.feet_now(group.data))
    player.segment, player.last_sample = old, old.sample(0.5)
    player._switch(0.5, new, 0.2)
    assert player.blend.source is old  # the old stroke keeps playing as it fades
    player._switch(0.5, new, 0.2)  # another try at the same instant (plan's alternatives)
    assert player.blend.source is old
    # Once the old stroke has ended: from its last pose, held.
    player.segment, player.blend = old, None
    player._switch(old.end_s + 0.1, new, 0.2)
    assert player.blend.source is player.last_sample
    # The hinges' speed limits: 1.2 x the fastest any of the player's strokes moves each, at least 5 rad/s.
    limits = player.body.qp.speed_limits
    for ss in player.library.strokes.values():
        for st in ss:
            assert np.all(np.abs(player.track(st).qvel[:, 6:]) * 1.2 <= limits + 1e-9)
    assert np.all(limits >= 5.0)


def test_no_contact_is_planned_in_the_last_50_ms_before_the_balls_next_bounce(library) -> None:
    """A ball at rest 0.44 m above the table's surface (its centre 1.20 m up, 0.42 m above where it
    touches, after its bounce on this side): in vacuum it lands after sqrt(2 0.42 / g) = 0.2926 s, drag
    only delays that (by a few ms at these speeds). Without the margin the last strikable state is where
    it falls past 0.80 m (0.2856 s in vacuum); with it none is later than the bounce less 0.05 s."""
    from sim_backend.ballistics.flight import BallState
    from sim_backend.skill.ball_control import BallControl, BallControlLimits

    ball = BallState(0.0, (-1.0, 0.0, 1.20), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    t_vacuum = math.sqrt(2 * (1.20 - 0.02 - 0.76) / 9.81)
    last = {}
    for margin in (0.0, 0.05):
        control = BallControl(library, BallPhysics(), BallControlLimits(bounce_margin_s=margin))
        states = control.strikable(ball, 0, True)
        assert states and all(s.pos[2] >= 0.80 for s in states)
        last[margin] = states[-1].t_s
    fall_080 = math.sqrt(2 * (1.20 - 0.80) / 9.81)  # 0.2856 s in vacuum
    # The predicted states are 0.01 s apart: each bound within one of them.
    assert fall_080 - 0.01 <= last[0.0] <= fall_080 + 0.01
    assert t_vacuum - 0.05 - 0.01 <= last[0.05] <= t_vacuum - 0.05 + 0.01
    assert last[0.0] - last[0.05] >= 0.03


def _recorded_window(shot_index: int, skill: str):
    """Play one ball (see `_play_one_ball`) recording, at every body step, the time, which feet were planted,
    the paddle task's weight, its goal and the clip's own paddle and stance offset: (steps, segment, player)."""
    from sim_backend.wbc.body import BodyController

    seen, real = [], BodyController.step

    def step(self, t_s, data, cmd):
        seen.append((t_s, cmd.planted, cmd.paddle_weight, None if cmd.paddle is None else cmd.paddle.pos.copy(),
                     cmd.sample.paddle_pos.copy()))  # fmt: skip
        return real(self, t_s, data, cmd)

    BodyController.step = step
    try:
        segment, rec, player = _play_one_ball({}, shot_index, skill)
    finally:
        BodyController.step = real
    return seen, segment, player


def test_the_contact_window_opens_half_a_second_before_the_contact() -> None:
    """The paddle task carries its contact weight from 0.5 s before the planned contact to 0.05 s after it, and
    its goal reaches the planned contact point 0.15 s after the window opens (the aim's ramp), not before."""
    cfg = WbcPlayerConfig()
    assert cfg.weights.contact_before_s == 0.5
    # Launcher ball 0 (seed 0), a backhand push planned 0.8 s before its contact.
    seen, seg, _ = _recorded_window(0, "backhand_push")
    window = [s for s in seen if s[2] == cfg.weights.paddle_contact]
    assert window and seg.t_contact_s - 0.5 > seen[0][0] + 0.2
    assert window[0][0] == pytest.approx(seg.t_contact_s - 0.5, abs=1.5 / 240)
    assert window[-1][0] == pytest.approx(seg.t_contact_s + cfg.weights.contact_after_s, abs=1.5 / 240)
    assert all(seg.t_contact_s - 0.5 - 1e-9 <= s[0] for s in window)
    stance = np.array([seg.com_offset[0], seg.com_offset[1], 0.0])
    # At the window's first step the goal is the clip's paddle where the feet put it; from 0.15 s on, the
    # clip's paddle moved by the aim (its path carried onto the planned contact).
    assert np.linalg.norm(window[0][3] - (window[0][4] + stance)) < 0.005
    late = [s for s in window if s[0] >= seg.t_contact_s - 0.35 + 1e-9]
    assert all(
        np.linalg.norm(s[3] - (s[4] + seg.paddle_shift)) < 1e-6 for s in late if s[0] <= seg.t_contact_s
    )


def test_the_capture_point_gives_way_to_the_balance_plan_while_the_feet_step(library) -> None:
    player, d = _ready_player(library)
    asked = []
    step = player.body.step

    def logged(t, data, cmd):
        asked.append((t, cmd.capture, cmd.com_plan is not None))
        return step(t, data, cmd)

    player.body.step = logged
    feet = player.feet_now(d)
    player._move_to(0.0, d, feet + np.array([0.0, -0.25, 0.0]), 0.9)  # a side step to the right
    assert player.steps and player.balance is not None
    dt = player.model.opt.timestep
    for k in range(int(1.3 / dt)):
        mujoco.mj_step1(player.model, d)
        player.act(k * dt, d)
        mujoco.mj_step2(player.model, d)
    planned = [cap for t, cap, has_plan in asked if has_plan]
    after = [cap for t, cap, has_plan in asked if not has_plan]
    assert planned and not any(planned)  # the plan carries the CoM: no capture point
    assert after and all(after)  # standing again: the capture point holds


def test_the_chooser_counts_a_clip_held_back_from_the_net_as_stance_left_to_the_arm() -> None:
    """A push clip may be placed at most so far toward the net (its thighs would be in the table): where a
    ball instant needs it further, the player holds the clip back and the arm reaches the rest. Counted by
    the chooser, a later instant that needs no holding back wins over an earlier one the feet stand for."""
    from types import SimpleNamespace

    from sim_backend.ballistics.flight import BallState
    from sim_backend.wbc.choice import ChoiceCosts, StanceChooser

    stroke = SimpleNamespace(contact_pos=np.array([0.3, -0.2, 0.95]), contact_s=0.5)
    control = SimpleNamespace(
        library=SimpleNamespace(strokes={"forehand_push": [stroke]}), config=SimpleNamespace(max_late_s=0.15)
    )
    feet0 = {id(stroke): np.array([[0.0, -0.15, 0.03], [0.0, 0.15, 0.03]])}
    # Ball instants: A at 2.0 s, 1.0 m from the table's centre line (the clip there: shift x = -1.0 - 0.3);
    # B at 2.2 s, 0.1 m further back (shift -1.4), both with time for both feet to step (0.45 s a step).
    # The feet stand where A's clip puts them.
    a = BallState(2.0, (-1.0, -0.2, 0.95), (-2.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    b = BallState(2.2, (-1.1, -0.2, 0.95), (-2.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    feet = np.array([[-1.3, -0.15, 0.03], [-1.3, 0.15, 0.03]])
    args = ([a, b], 0.0, 0.0, feet, 0.0, "forehand_push", 1.0, (-1.3, 0.0))
    costs = ChoiceCosts(state_stride=1)
    free = StanceChooser(control, feet0, TIMING, 0.3, costs)._ranked(*args)
    assert free[0].choice.t_contact_s == 2.0 and free[0].residual_m == pytest.approx(0.0)
    # Held at shift x <= -1.4: A's clip goes 0.1 m back (its stance with it) and leaves 0.1 m to the arm.
    held = StanceChooser(control, feet0, TIMING, 0.3, costs, forward_limit={id(stroke): -1.4})
    ranked = held._ranked(*args)
    assert ranked[0].choice.t_contact_s == 2.2
    assert ranked[0].choice.shift[0] == pytest.approx(-1.4)
    # Both instants now stand at x = -1.4: the same steps back, and A's 0.1 m held back on top (4 / m).
    both = {c.choice.t_contact_s: c for c in held._ranked([a], *args[1:]) + held._ranked([b], *args[1:])}
    assert both[2.0].residual_m - both[2.2].residual_m == pytest.approx(0.1)
    assert both[2.0].cost - both[2.2].cost == pytest.approx(costs.residual * 0.1)


def test_a_rollout_predicts_the_paddle_at_the_contact_step_and_leaves_the_player_as_it_was(
    library, monkeypatch
) -> None:
    """`_predict_paddle` runs this body on a copy of its world to the planned contact step: the paddle velocity
    it predicts is the one the real run then has at that step, and a drill with the rollouts plays exactly as
    one without (the player's state, the QP's warm start and the world are all left as they were)."""
    from training.drill import run_drill

    def drill(predict: bool) -> list[dict]:
        made = []

        config = WbcPlayerConfig(reaim_before_s=0.12 if predict else 0.0)

        def make(group, physics):
            made.append(
                WholeBodyPlayer(group.model, group.world.players[0], library, physics, 0, 0.0, config)
            )
            return made[-1]

        if predict:

            def reaim(self, t_s, data, seg):  # the prediction alone, nothing changed
                seg.predicted_vel = self._predict_paddle(t_s, data, seg)

            monkeypatch.setattr(WholeBodyPlayer, "_reaim", reaim)
        run_drill(PlayerConfig(), make, 2, seed=3, motors=True)
        return made[0].contacts

    plain, predicted = drill(False), drill(True)
    assert len(plain) == len(predicted) >= 2
    for a, b in zip(plain, predicted, strict=True):
        assert a["vel"] == b["vel"] and a["pos_error_m"] == b["pos_error_m"]  # the same play, bit for bit
        assert b["predicted_vel"] is not None and np.allclose(b["predicted_vel"], b["vel"], atol=1e-9)


def test_a_directed_shots_speed_class_sets_the_swing_paces_tried(library) -> None:
    """A slow shot swings at 0.55 or 0.4 of the clip's pace, a fast one at 1 or 0.85 (WbcPlayerConfig)."""
    from sim_backend.ballistics.flight import BallState
    from sim_backend.ballistics.launcher import BallLauncher, LaunchSpec

    player, d = _ready_player(library)
    shot = BallLauncher(0, LaunchSpec(), BallPhysics()).sample(np.random.default_rng(0))
    ball = BallState(0.0, shot.pos, shot.vel, shot.spin)
    paces = {}
    for speed in ("slow", "fast"):
        player.reset(0.0, d)
        player.speed = speed
        assert player.plan(ball, False, (0.8, 0.0), None, 0.0, d)
        track = player.segment.track
        paces[speed] = next(pace for (_, pace), tr in player._tracks.items() if tr is track)
    assert paces["slow"] in (0.55, 0.4) and paces["fast"] in (1.0, 0.85), paces


def test_a_directed_shots_arc_refuses_faces_that_pass_the_net_lower(library) -> None:
    """Asked for 0.15 m more clearance than its own aim gave, the player's aimed face clears the net by that."""
    from sim_backend.ballistics.flight import BallState
    from sim_backend.ballistics.launcher import BallLauncher, LaunchSpec

    player, d = _ready_player(library)
    shot = BallLauncher(0, LaunchSpec(), BallPhysics()).sample(np.random.default_rng(0))
    ball = BallState(0.0, shot.pos, shot.vel, shot.spin)

    def clearance(arc: float) -> float:
        player.reset(0.0, d)
        player.arc_m = arc
        assert player.plan(ball, False, (0.8, 0.0), None, 0.0, d)
        seg = player.segment
        assert np.isfinite(seg.aim_miss_m)
        swing = seg.at_contact.paddle_vel * seg.swing_scale
        _, clear = player.planner.struck_landing(
            seg.choice.ball_at_contact(), tuple(seg.aim_normal), tuple(swing)
        )
        return clear

    own = clearance(0.0)
    asked = own + 0.15
    got = clearance(asked)
    print(f"[test_wbc_player] arc: own clearance {own:.3f} m, asked {asked:.3f}, aimed {got:.3f}")
    assert got >= asked


def test_a_directed_shots_spin_refuses_faces_that_do_not_give_it(library) -> None:
    """Asked for a spin, the player's aimed face sends the ball with it (by the racket model, checked with
    `has_spin` on the outgoing ball); where no face of the stroke gives it and lands, it says so and plays
    the stroke without (the ball's spin from that stroke is whatever its swing gives)."""
    from sim_backend.ballistics.flight import BallState
    from sim_backend.ballistics.launcher import BallLauncher, LaunchSpec
    from sim_backend.ballistics.planner import has_spin

    player, d = _ready_player(library)
    given = {}
    for seed in range(3):
        shot = BallLauncher(0, LaunchSpec(), BallPhysics()).sample(np.random.default_rng(seed))
        ball = BallState(0.0, shot.pos, shot.vel, shot.spin)
        for spin in ("top", "back", "side"):
            player.reset(0.0, d)
            player.events.clear()
            player.spin = spin
            assert player.plan(ball, False, (0.8, 0.0), None, 0.0, d)
            seg = player.segment
            swing = seg.at_contact.paddle_vel * seg.swing_scale
            out = player.planner.struck(seg.choice.ball_at_contact(), tuple(seg.aim_normal), tuple(swing))
            if seg.spin:  # aimed with the spin
                assert np.isfinite(seg.aim_miss_m) and has_spin(spin, out.vel_out, out.spin_out)
            else:
                assert any("gives " + spin + "spin" in e for e in player.events), player.events
            given[(seed, spin)] = bool(seg.spin)
    print(f"[test_wbc_player] spin given: {given}")
    assert sum(given.values()) >= 3  # most asks are met: each of these balls has a face for some spin


def test_spin_classes_by_the_balls_flight_and_a_brush_to_the_left_spins_it_about_minus_z() -> None:
    from sim_backend.ballistics.planner import brush_vector, has_spin
    from sim_backend.ballistics.racket import hit

    # Flying +x, spinning about +y: the top moves forward, topspin; -x with +y: backspin (its top moves +x).
    assert has_spin("top", (5.0, 0.0, 0.0), (0.0, 30.0, 0.0)) and not has_spin(
        "back", (5.0, 0.0, 0.0), (0.0, 30.0, 0.0)
    )
    assert has_spin("back", (-5.0, 0.0, 0.0), (0.0, 30.0, 0.0)) and not has_spin(
        "top", (5.0, 0.0, 0.0), (0.0, 10.0, 0.0)
    )
    # A racket brushing a ball to the flight's left (the planner's sidespin), flying either way: spin about -z.
    for vx in (4.0, -4.0):
        v_out = (vx, 0.0, 1.0)
        n = (np.sign(vx), 0.0, 0.0)  # the face toward the incoming ball (it comes from where it is sent)
        brush = np.array(brush_vector("side", v_out))
        imp = hit(
            (-vx, 0.0, 0.0), (0.0, 0.0, 0.0), n, tuple(np.array([0.5 * vx, 0.0, 0.0]) + brush), 0.9, 0.5
        )
        assert imp.spin_out[2] < -20.0 and has_spin("side", imp.vel_out, imp.spin_out)


def test_a_commanded_skill_the_feet_cannot_reach_in_time_can_be_played_by_a_reaching_variation(
    library,
) -> None:
    """A low ball passing 0.3 m to the player's right (its forehand side), reachable in 0.55-0.75 s, when a step
    needs 0.9 s: the commanded backhand push's usual contacts are 0.05 m right of the stance or 0.09 m left,
    its reaching variations' 0.2 m right, so a reaching one leaves the least to the arm (0.13 m against 0.28).
    Played with no skill asked, the ball gets a forehand stroke and no reaching variation is ranked."""
    from sim_backend.ballistics.flight import BallState
    from sim_backend.wbc.stance import is_reach

    base, d = _ready_player(library)
    player = WholeBodyPlayer(base.model, base.p, library, BallPhysics(), 0, 0.0, WbcPlayerConfig(reach=True))
    player.reset(0.0, d)
    feet = player.feet_now(d)
    body = player.body_xy(d)
    states = [
        BallState(
            t, (body[0] + 0.37 + 2.0 * (0.75 - t), body[1] - 0.3, 0.87), (-2.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        )
        for t in np.arange(0.55, 0.76, 0.01)
    ]
    ch = player.chooser
    asked = ch._ranked(states, 0.0, 0.0, feet, 0.0, "backhand_push", player.lateral_sign, body)
    assert is_reach(asked[0].choice.stroke)
    usual = [c for c in asked if not is_reach(c.choice.stroke)]
    assert asked[0].residual_m < min(c.residual_m for c in usual) - 0.1
    free = ch._ranked(states, 0.0, 0.0, feet, 0.0, None, player.lateral_sign, body)
    assert free and {c.choice.skill for c in free} <= {"forehand_push", "forehand_drive"}
    assert not any(is_reach(c.choice.stroke) for c in free)
    # Off (the default, WbcPlayerConfig.reach): none is ranked, and the player's library has none.
    assert not base.chooser.reaching
    off = base.chooser._ranked(states, 0.0, 0.0, feet, 0.0, "backhand_push", base.lateral_sign, body)
    assert off and not any(is_reach(c.choice.stroke) for c in off)
    assert not any(is_reach(st) for ss in base.library.strokes.values() for st in ss)
