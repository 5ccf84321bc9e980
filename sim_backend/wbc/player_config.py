"""The whole-body player's settings (sim_backend.wbc.player), each with what measured it."""

from __future__ import annotations

from dataclasses import dataclass

from sim_backend.skill.ball_control import BallControlLimits
from sim_backend.wbc import tasks as T
from sim_backend.wbc.footsteps import StepTiming


@dataclass(frozen=True)
class WbcPlayerConfig:
    """How the whole-body player plays: stroke paces, footwork timing, contact window, aim and limits."""

    # Strokes slowed to what the body can follow through (docs/wbc.md): the forehand drive's follow-through
    # needs more hip torque than the motors have at its authored pace; the smash does not stand at it.
    paces: tuple[tuple[str, float], ...] = (("forehand_drive", 0.85), ("forehand_smash", 0.65))
    limits: BallControlLimits = BallControlLimits(
        max_shift_m=0.9, max_shift_speed_mps=3.0, max_aim_yaw_rad=0.15, max_late_s=0.15
    )
    # A 0.28 s weight shift before each lift, about the balance pendulum's time constant (1 / omega = 0.31 s
    # at the CoM's 0.93 m): the CoM is over the stance foot when it lifts. 0.1 tipped the body toward the
    # swing foot while the stroke's backswing ran (100 drill balls, seeds 0 and 1, 79 / 69 returned with
    # 0.1, 85 / 72 with 0.16, when the capture point still bound the shift). Since `plan_over_capture`,
    # 40 humanoid rallies (seeds 21-24): 0.16 s 8.65 returns per rally, 6 falls; 0.22 11.3, 1 fall; 0.28
    # 17.8, no fall; 0.34 16.4, no fall. Drill (300 balls, seeds 0 and 1): 0.16 257 + 255, 1 fall; 0.22
    # 252 + 257, 2 falls; 0.28 263 + 257, no fall; hard balls 91 of 150 with each (docs/wbc.md).
    timing: StepTiming = StepTiming(
        shift_s=0.28, swing_s=0.27, settle_s=0.05, min_move_m=0.05, max_step_m=0.4
    )
    steps_before_contact_s: float = 0.3  # feet planted from this long before a contact
    blend_s: float = 0.25  # posture blend into a new stroke (shorter when the stroke starts sooner)
    recover_after_s: float = 0.15  # after a stroke clip ends, back to the ready stance
    recover_blend_s: float = 0.5
    follow_through_pace: float = 0.6  # the clip after its contact window, this much slower
    aim_ramp_s: float = 0.15  # the window's goal moves onto the planned contact over this long
    recover_home: bool = True  # step back toward the home stance after a stroke
    # How close to the table (toward the net, m) a stroke clip may be placed beyond where it was
    # authored: the push clips' thighs are inside the table's edge there.
    max_forward_shift_m: tuple[tuple[str, float], ...] = (("forehand_push", -0.1), ("backhand_push", -0.1))
    # The stroke chooser counts what the forward limit holds back as stance the feet leave to the arm, so that
    # it picks a ball instant (a later one, nearer the body) that needs no holding back. Measured (session 19):
    # held-back pushes 38 % -> 16 %, but no gain the rallies or the drill resolve (drill 1025 of 1200 against
    # 1024, with the clips allowed 0.1 m nearer); off.
    choose_for_forward_limit: bool = False
    com_drop_per_m: float = 0.5  # lower the CoM this much per metre of extra front-back stagger
    # The contact window (the paddle task at its contact weight, the goal carried onto the planned contact)
    # opens 0.5 s before the contact, not the tasks' 0.3: the strokes that met the ball more than 5 cm off
    # were still 16 cm from their goal 0.15 s before it (the good 7.8 cm; docs/wbc.md, "Where the paddle is
    # lost"). Drill, 300 balls of seeds 0 and 1 and 150 hard balls (seed 0): 0.3 s 252 + 245 returned, 1 + 0
    # falls, hard 77 / 2 falls; 0.5 s 257 + 246, 1 + 3 falls, hard 90 / 1; 0.4 s 248 / 2 and 0.6 s 253 / 2
    # (seed 0). Humanoid rallies (hits after the serve, seeds 11 and 12): 6.9 and 4.1 -> 7.4 and 8.1.
    # The blade's spin about its own face normal (which the ball does not feel) at 0.1 of the paddle task's other
    # rows: held in full it put the right wrist on its range at the end of a reach and took the arm's speed
    # (counterfactual rollouts: the range-bound forehand pushes 0.57 -> 1.00 of their speed with the wrist
    # free). Drill 4 x 300 balls 1024 -> 1066 returned (docs/wbc.md, "The paddle at the contact step").
    weights: T.TaskWeights = T.TaskWeights(contact_before_s=0.5, paddle_spin=0.1)
    feasible: bool = True  # play the feasible library's strokes (presets/motions_feasible) where it has them
    # A commanded skill may be played by its reaching variations (the contact 0.22 m beside the usual one, the
    # feet where they are) where its usual stance is beyond the steps. Drill, 900 balls (seeds 0-2): the
    # commanded skill played 0.46 -> 0.58 of the strokes, skill accuracy 0.37 -> 0.46, returned 810 -> 800,
    # hard balls 93 -> 99 of 150; but every stroke of a match has a commanded skill, and humanoid rallies were
    # shorter with them (17.8 +/- 3.6 against 20.9 +/- 3.1 returns, seeds 51-52): off by default
    # (docs/wbc.md, "Reaching variations").
    reach: bool = False
    # Each stroke is played at the fastest of these paces whose aimed face lands on target within
    # `max_face_turn_deg` of the clip's own face at the contact (else at the one with the least miss plus
    # `face_turn_cost_m_per_rad` x turn): a fast swing aimed at a short target needs a glancing face far
    # from the clip's, and the ~80 deg turns that took fell (100 drill balls: the falls' median turn
    # 80-87 deg, the standing strokes' 20-35 deg). Faces are also aimed deeper than a short target
    # (`face_for_stroke`); none turns more than `face_turn_limit_deg`.
    swing_paces: tuple[float, ...] = (1.0, 0.85, 0.7, 0.55, 0.4)
    # A directed shot's speed class plays only these of the paces (the same rule among them).
    speed_paces: tuple[tuple[str, tuple[float, ...]], ...] = (
        ("fast", (1.0, 0.85)), ("medium", (0.85, 0.7, 0.55)), ("slow", (0.55, 0.4))
    )  # fmt: skip
    # Where no pace lands the ball (a fast topspin ball met rising, measured: no face within 50 deg of
    # an upward swing at any pace keeps it on the table): a block, the paddle path in the contact window
    # shrunk to this much of the clip's about its contact point (the ball's own speed returns it).
    block_scale: float = 0.3
    block_follow: float = 0.5  # a block's follow-through this much slower again
    max_face_turn_deg: float = 40.0
    face_tolerance_m: float = 0.15  # an aimed face landing this close to the target counts as on target
    face_turn_cost_m_per_rad: float = 1.0  # landing miss traded for the face's turn from the clip's
    # No aimed face turns further from the clip's (else the clip's face). 50 before the joint-speed bounds and
    # the light CoM height; since, on the report's 300 + 150 balls (seed 0): 50 -> 251 + 70 returned, 0 + 1
    # falls; 65 -> 253 + 77, 0 + 1; 80 -> 243 + 83, 7 + 2 (the hard balls' fast topspin wants the turn, the
    # training balls fall over it).
    face_turn_limit_deg: float = 65.0
    # This long before a contact the body is rolled out to the contact step on a copy of the body world; where
    # the face aimed would not land the ball with the paddle velocity it will have then, the face is aimed again
    # for that velocity (within `reaim_turn_deg` of the aimed one). 0: never. With the free spin, drill 4 x 300
    # balls 1066 -> 1081; rallies (seeds 51-54, 40) 16.4 before either -> 20.2 spin -> 22.5 both.
    reaim_before_s: float = 0.1
    reaim_margin_m: float = 0.05
    reaim_turn_deg: float = 45.0
    # A new stroke planned while the last one still plays crossfades from it (its motion carries on as it
    # fades) instead of from its pose held still, which stopped a follow-through's swing in one step.
    crossfade: bool = True
    # The hinges kept within this much of the fastest any stroke of the library moves them (at least
    # `min_joint_speed`, rad/s): the QP's own solutions otherwise swung free arms, neck and wrists at 40-100
    # rad/s (docs/wbc.md, "Joint speeds").
    joint_speed_scale: float | None = 1.2
    min_joint_speed: float = 5.0
    # While a balance plan carries the CoM over steps, the QP has no capture-point constraint on the feet of
    # the moment: the constraint extrapolates the present CoM acceleration 0.3 s ahead against the support
    # polygon the next lift is about to shrink, and held back the weight shift the plan asks before a lift
    # (a rally step, measured: 28 of the 83 N forward; the CoM stayed 10 cm behind the stance foot, fell back
    # over the swing and the QP met the plan by turning the whole body, arms thrown 0.6-0.9 m off the
    # clip's). With the 0.16 s shift of then, rallies (40, seeds 21-24): 6.7 -> 8.7 returns, strokes > 5 cm
    # off their goal 8.2 -> 4.8 %; drill seed 1 (300 balls) 246 / 5 falls -> 255 / 0 (docs/wbc.md, "Why
    # rallies end").
    plan_over_capture: bool = True
