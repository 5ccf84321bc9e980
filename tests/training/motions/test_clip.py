"""The clip format: round trip, byte-reproducible files, and refusal of bad clips with the reason."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sim_backend.skill.motion_clip import ClipError, load_clip, save_clip
from training.motions.kinematics import make_clip, player_model


@pytest.fixture(scope="module")
def ready_clip():
    pm = player_model()
    q = np.repeat(pm.ready_qpos()[None], 8, axis=0)
    return make_clip(pm, q, 120.0, "ready", -1, np.ones((8, 2), bool), {"name": "test", "params": {}}, "t")


def test_round_trip_and_reproducible_bytes(ready_clip, tmp_path):
    a, b = save_clip(ready_clip, tmp_path / "a.npz"), save_clip(ready_clip, tmp_path / "b.npz")
    assert a.read_bytes() == b.read_bytes()
    back = load_clip(a)
    np.testing.assert_array_equal(back.qpos, ready_clip.qpos)
    np.testing.assert_allclose(back.body_pos, ready_clip.body_pos, atol=1e-6)
    assert back.skill == "ready" and back.contact_frame == -1 and back.fps == 120.0
    # A still pose has a still paddle.
    np.testing.assert_allclose(back.paddle_vel, 0.0, atol=1e-9)


def _broken(clip, **changes):
    return dataclasses.replace(clip, **changes)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda c: {"qpos": c.qpos[:, :-1]}, "30 joints"),
        (lambda c: {"fps": 30.0}, "fps"),
        (lambda c: {"skill": "lob"}, "skill"),
        (lambda c: {"contact_frame": 3}, "contact_frame"),
    ],
)
def test_bad_clips_are_refused_with_the_reason(ready_clip, tmp_path, change, message):
    with pytest.raises(ClipError, match=message):
        save_clip(_broken(ready_clip, **change(ready_clip)), tmp_path / "x.npz")
    assert not (tmp_path / "x.npz").exists()


def test_nan_and_joint_limits_are_named(ready_clip, tmp_path):
    q = ready_clip.qpos.copy()
    q[5, 10] = math.nan
    with pytest.raises(ClipError, match="qpos: non-finite value .* at frame 5"):
        save_clip(_broken(ready_clip, qpos=q), tmp_path / "x.npz")
    # docs/bodies.md: right_elbow (hinge 9) is limited to -160 .. 0 deg; +5 deg is outside.
    q = ready_clip.qpos.copy()
    q[2, 7 + 9] = math.radians(5.0)
    with pytest.raises(ClipError, match="right_elbow at frame 2 is 5.00 deg"):
        save_clip(_broken(ready_clip, qpos=q), tmp_path / "x.npz")


def test_loading_names_the_file_and_field(ready_clip, tmp_path):
    path = save_clip(ready_clip, tmp_path / "ok.npz")
    with np.load(path) as z:
        fields = {k: z[k] for k in z.files if k != "paddle_vel"}
    np.savez(tmp_path / "bad.npz", **fields)
    with pytest.raises(ClipError, match=r"bad.npz: file: missing fields \['paddle_vel'\]"):
        load_clip(tmp_path / "bad.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ClipError, match="junk.npz: not a readable clip"):
        load_clip(tmp_path / "junk.npz")
