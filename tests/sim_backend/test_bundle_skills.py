"""A bundle records the skill table it was made with; a bundle made for another table is refused by name."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sim_backend.skill.bundle import BundleError, Segment, Spec, load_bundle, save_bundle
from sim_backend.skill.catalog import NUM_SKILLS, SKILLS

REPO = Path(__file__).resolve().parents[2]
PAPER_SKILLS = ["forehand_drive", "forehand_push", "forehand_smash", "backhand_drive", "backhand_push"]


def _save(path: Path, **extra) -> Path:
    manifest = {
        "name": "t", "kind": "test", "skill": None, "control_hz": 30.0,
        "obs_spec": Spec((Segment("skill_one_hot", 5),)).to_json(),
        "action_spec": Spec((Segment("a", 2),)).to_json(), "activation": "relu", "output": "identity", **extra,
    }  # fmt: skip
    return save_bundle(path, manifest, np.zeros(5), np.ones(5), 5.0, [np.ones((2, 5))], [np.zeros(2)])


def test_the_skill_table_is_the_papers_five_skills() -> None:
    assert list(SKILLS) == PAPER_SKILLS and NUM_SKILLS == 5


def test_a_saved_bundle_records_its_skills_and_loads(tmp_path: Path) -> None:
    policy = load_bundle(_save(tmp_path / "b.npz"))
    assert policy.manifest["skills"] == PAPER_SKILLS


def test_a_bundle_for_another_skill_table_is_refused_naming_both(tmp_path: Path) -> None:
    swapped = [PAPER_SKILLS[1], PAPER_SKILLS[0], *PAPER_SKILLS[2:]]
    path = _save(tmp_path / "other.npz", skills=swapped)
    with pytest.raises(
        BundleError,
        match="made for the skills forehand_push, forehand_drive, .*this sim_backend plays forehand_drive, forehand_push",
    ):
        load_bundle(path)


@pytest.mark.parametrize("name", ["tracker.npz", "ball_control.npz", "mixer.npz"])
def test_shipped_bundles_from_before_the_record_load_unchanged(name: str) -> None:
    path = REPO / "presets" / "controllers" / name
    with np.load(path, allow_pickle=False) as npz:
        assert "skills" not in json.loads(str(npz["manifest"][()]))
    assert load_bundle(path).kind in ("imitation", "ball_control", "mixer")
