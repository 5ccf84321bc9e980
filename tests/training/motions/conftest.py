"""Shared fixtures: the shipped library, loaded once."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sim_backend.skill.motion_clip import MotionClip, load_clip

LIBRARY = Path(__file__).resolve().parents[3] / "presets" / "motions"


@pytest.fixture(scope="session")
def manifest() -> dict:
    return json.loads((LIBRARY / "manifest.json").read_text())


@pytest.fixture(scope="session")
def library(manifest: dict) -> dict[str, MotionClip]:
    return {c["name"]: load_clip(LIBRARY / c["file"]) for c in manifest["clips"]}
