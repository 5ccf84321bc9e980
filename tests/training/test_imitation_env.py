"""The imitation env: reference state initialisation, relative PD targets, tracking reward, early termination."""

from __future__ import annotations

import numpy as np

from sim_backend.world.humanoid import joint_names
from training.imitation.env import ImitationEnv
from training.motions.kinematics import make_clip, player_model


def _arm_swing_clip(amplitude_rad: float = 0.4):
    pm = player_model()
    p = pm.player
    ready = pm.ready_qpos()[p.root_qpos.start : p.joint_qpos.stop]
    fps, frames = 60.0, 120
    qpos = np.tile(ready, (frames, 1))
    shoulder = 7 + list(joint_names(pm.config)).index("right_shoulder_y")
    qpos[:, shoulder] += amplitude_rad * np.sin(2 * np.pi * np.arange(frames) / fps)
    return make_clip(
        pm, qpos, fps, "forehand_drive", 60, np.ones((frames, 2), bool), {"name": "test", "params": {}}
    )


def test_reset_starts_on_a_clip_frame_with_its_velocities():
    clip = _arm_swing_clip()
    env = ImitationEnv(4, [clip], seed=3)
    p = env.player
    for i in range(4):
        f = int(round(-env.refs[i].current.t0_s * clip.fps))
        assert np.allclose(env.bodies.qpos[i, p.root_qpos.start : p.joint_qpos.stop], clip.qpos[f])
        # Hinge velocity of the swinging shoulder: the forward difference of the clip's angles.
        j = list(joint_names(clip.config)).index("right_shoulder_y")
        expected = (clip.qpos[f + 1, 7 + j] - clip.qpos[f, 7 + j]) * clip.fps
        assert np.isclose(env.bodies.qvel[i, p.joint_qvel.start + j], expected)


def test_zero_offsets_track_an_easy_clip_and_bad_offsets_score_less():
    clip = _arm_swing_clip()
    env = ImitationEnv(8, [clip], seed=0)
    good = [env.step(np.zeros((8, 31))) for _ in range(40)]
    assert min(r.reward.min() for r in good) > 0.9  # five terms, weights summing to 1, all near exp(0)
    assert not any(r.info["failed"].any() for r in good)
    env = ImitationEnv(8, [clip], seed=0)
    bad = [env.step(np.full((8, 31), 0.6)) for _ in range(40)]
    assert np.mean([r.reward.mean() for r in bad]) < 0.6


def test_falling_terminates_and_resets():
    clip = _arm_swing_clip(0.0)
    env = ImitationEnv(2, [clip], seed=0)
    # Knees and hips driven to their limits fold the body: the pelvis drops or it drifts off the clip.
    crouch = np.zeros((2, 31))
    names = list(joint_names(clip.config))
    for n in ("right_knee", "left_knee"):
        crouch[:, names.index(n)] = 1.0
    for n in ("right_hip_y", "left_hip_y"):
        crouch[:, names.index(n)] = -1.0
    failed = np.zeros(2, bool)
    for _ in range(90):
        r = env.step(crouch * 4)
        failed |= r.info["failed"]
    assert failed.all()
    assert np.all(env.bodies.qpos[:, env.player.root_qpos.start + 2] > 0.7)  # reset to a standing frame


def test_sequence_mode_chains_placed_clips_within_the_shift_and_yaw_limits():
    from training.imitation.env import ImitationConfig

    clip = _arm_swing_clip(0.2)
    cfg = ImitationConfig(sequence=True, max_shift_m=0.3, max_yaw_rad=0.35, max_hold_s=0.2)
    env = ImitationEnv(4, [clip], cfg, seed=1)
    firsts = [r.current for r in env.refs]
    refs_seen = []
    last_root = None
    max_jump = 0.0
    for _ in range(150):
        result = env.step(np.zeros((4, 31)))
        q, _, _, _, _ = env._reference(0)
        if last_root is not None:
            ok = ~result.done
            max_jump = max(
                max_jump, float(np.max(np.linalg.norm(q[ok, 0:2] - last_root[ok], axis=1), initial=0))
            )
        last_root = q[:, 0:2]
        refs_seen.extend(
            r.current for r in env.refs if r.current not in firsts and r.current not in refs_seen
        )
    assert refs_seen, "no clip was chained after the first"
    for placement in refs_seen:
        assert abs(placement.yaw) <= 0.35 * 8 + 1e-9  # yaw accumulates over chained clips
    # Consecutive reference roots (30 Hz) never jump: chained clips are blended in. A 0.3 m shift over the
    # 0.25 s blend moves the root at most ~2.5 cm per step (smoothstep peak 1.5x), plus the clip's own motion.
    assert max_jump < 0.06


def test_footwork_mode_steps_toward_strokes_that_start_to_the_side_as_the_runtime_does():
    """With `footwork=True` a chained stroke that starts more than 0.15 m to the side of the body comes
    after a side step toward it (the runtime's `footwork_before`): the step starts where the body
    stands, plays at most 1.8x faster than captured and its stepping ends by the stroke's start + 0.2 s;
    the stroke's contact is a ball's lead time (0.4-1.0 s) after the chain, or later where its clip
    would otherwise start more than 0.25 s late."""
    from pathlib import Path

    from sim_backend.skill.motion_clip import load_clip
    from sim_backend.skill.reference import rot_z
    from training.imitation.env import ImitationConfig

    motions = Path(__file__).resolve().parents[2] / "presets" / "motions"
    names = ["forehand_push_00", "backhand_push_00", "shuffle_left", "shuffle_right"]
    clips = [load_clip(motions / f"{n}.npz") for n in names]
    cfg = ImitationConfig(sequence=True, footwork=True, max_shift_m=0.6, max_yaw_rad=0.0, max_hold_s=0.1)
    env = ImitationEnv(6, clips, cfg, seed=3)
    steps_seen, strokes_seen = 0, 0
    last = [r.current for r in env.refs]
    for _ in range(240):
        body = env.bodies.qpos[:, env.player.root_qpos][:, 0:2].copy()
        t_before = env.time_s.copy() + env.control_dt_s
        result = env.step(np.zeros((6, 31)))
        for i, ref in enumerate(env.refs):
            cur = ref.current
            before, last[i] = last[i], cur
            if cur is before or result.done[i] or cur.stroke.clip.contact_frame < 0:
                continue
            strokes_seen += 1
            t = t_before[i]
            lead = cur.t0_s + cur.stroke.contact_s - t
            assert 0.4 - 1e-6 <= lead <= max(1.0, cur.stroke.contact_s - 0.25) + 1e-6
            step = ref.previous  # (the clip before, unless a step was put between)
            if step is None or step is before:
                continue
            steps_seen += 1
            start = cur.sample(cur.t0_s)[0][0:2]
            side = (rot_z(cur.yaw).T @ np.array([*(start - body[i]), 0.0]))[1]
            assert abs(side) >= 0.15
            assert step.stroke.clip.skill == ("shuffle_left" if side > 0 else "shuffle_right")
            speed = step.stroke.clip.fps / clips[names.index(step.stroke.clip.skill)].fps
            assert 1.0 - 1e-9 <= speed <= 1.8 + 1e-9
            # The step starts at the body: its root at the chain time is where the body stood.
            assert np.linalg.norm(step.sample(t)[0][0:2] - body[i]) < 0.03
    assert strokes_seen >= 10 and steps_seen >= 2, (strokes_seen, steps_seen)
