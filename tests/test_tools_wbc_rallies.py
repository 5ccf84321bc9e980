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
