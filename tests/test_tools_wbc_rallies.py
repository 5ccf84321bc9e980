"""tools/wbc_rallies.py's measures, on hand-made inputs: how far a planted sole slides per stance."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def rallies():
    spec = importlib.util.spec_from_file_location("wbc_rallies", ROOT / "tools" / "wbc_rallies.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_stance_slides_as_far_as_its_sole_got_from_where_it_came_down(rallies) -> None:
    down = np.array([True] * 30 + [False] * 5 + [True] * 10 + [False] * 3 + [True] * 25)
    xy = np.zeros((len(down), 2))
    xy[:30, 0] = np.linspace(0.0, 0.02, 30)  # 2 cm in one direction over the stance
    xy[30:48] = [5.0, 5.0]  # in the air, then a 10-step touch (too short to be a stance)
    xy[48:] = [1.0, 1.0]
    xy[60] = [1.0, 1.013]  # out 1.3 cm and back: the furthest it got counts
    slides = rallies.stance_slides(down, xy, min_steps=24)
    assert slides == pytest.approx([0.02, 0.013])
    # A stance still planted when the record ends is counted too.
    assert rallies.stance_slides(np.ones(30, bool), np.zeros((30, 2))) == [0.0]


def test_a_soles_contacts_slide_at_its_point_velocity_and_not_when_it_rolls_about_them(rallies) -> None:
    import mujoco

    m = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body name="sole" pos="0 0 0.03"><freejoint/>'
        '<geom type="box" size="0.1 0.05 0.03"/></body></worldbody></mujoco>'
    )
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    body = m.body("sole").id
    toe, heel = (
        np.array([0.1, 0.0, 0.0]),
        np.array([-0.1, 0.0, 0.0]),
    )  # the sole's front and back on the floor
    # Sliding 0.2 m/s along x while turning 1 rad/s about z (the free joint's angular velocity is in the
    # body frame, here the world's): the toe moves at (0.2, 0.1), the heel at (0.2, -0.1), their mean (0.2, 0).
    d.qvel[:] = [0.2, 0.0, 0.0, 0.0, 0.0, 1.0]
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(rallies.contact_slip_velocity(m, d, body, toe[None]), [0.2, 0.1], atol=1e-12)
    np.testing.assert_allclose(rallies.contact_slip_velocity(m, d, body, np.stack([toe, heel])), [0.2, 0.0],
                               atol=1e-12)  # fmt: skip
    # Rolling onto the toe (turning about the y axis through it): the centre, 3 cm above the floor and 0.1 m
    # behind the toe, moves at -w x (toe - centre) = (0.03 w, 0, 0.1 w); the toe does not move.
    w = 2.0
    d.qvel[:] = [0.03 * w, 0.0, 0.1 * w, 0.0, w, 0.0]
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(rallies.contact_slip_velocity(m, d, body, toe[None]), [0.0, 0.0], atol=1e-12)
    assert np.linalg.norm(d.qvel[0:2]) > 0.05  # while the sole's centre moves 6 cm/s along the floor
