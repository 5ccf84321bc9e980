"""What runs record about how they were made reads the same on any machine."""

from __future__ import annotations

from pathlib import Path

from training.provenance import REPO, launch_command, portable, repo_relative


def test_the_launch_command_is_written_as_typed_from_the_repository() -> None:
    argv = ["/home/someone/checkout/training/__main__.py", "imitate", "--out", "runs/a b", "--set", "x=1"]
    assert launch_command(argv) == "python -m training imitate --out 'runs/a b' --set x=1"


def test_recorded_absolute_commands_become_portable_everywhere_in_a_record() -> None:
    old = "/work/main/training/__main__.py ball-control --balls 8192 --out runs/bc"
    record = {"command": old, "launches": [{"command": old, "samples": 3}], "note": old}
    out = portable(record)
    assert out["command"] == "python -m training ball-control --balls 8192 --out runs/bc"
    assert out["launches"] == [{"command": out["command"], "samples": 3}]
    assert out["note"] == old  # only commands are rewritten
    assert portable({"command": "python -m training smoke"}) == {"command": "python -m training smoke"}


def test_paths_inside_the_repository_are_recorded_relative_to_it(tmp_path: Path) -> None:
    assert (
        repo_relative(REPO / "presets" / "controllers" / "tracker.npz") == "presets/controllers/tracker.npz"
    )
    assert repo_relative(tmp_path / "x.npz") == str(tmp_path / "x.npz")
