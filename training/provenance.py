"""What a run records about how it was made, portable across machines: the command as typed from the
repository's root (`python -m training ...`, not the interpreter's absolute path of __main__.py), paths
relative to the repository, and the commit."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# An absolute path to a package's __main__.py at the start of a recorded command (what " ".join(sys.argv)
# wrote before commands were recorded portably).
_MAIN = re.compile(r"^\S*/(training|sim_backend)/__main__\.py(?=\s|$)")


def git_commit() -> str:
    out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO)
    return out.stdout.strip() or "unknown"


def repo_relative(path: str | Path) -> str:
    """`path` relative to the repository when it lies inside it (as given otherwise)."""
    p = Path(path)
    try:
        return p.resolve().relative_to(REPO).as_posix()
    except ValueError:
        return str(path)


def launch_command(argv: list[str] | None = None) -> str:
    """The command line of this process as `python -m training ARGS` (arguments quoted where needed)."""
    argv = sys.argv if argv is None else argv
    return portable_command(" ".join([argv[0], *(shlex.quote(a) for a in argv[1:])]))


def portable_command(command: str) -> str:
    """A recorded command with an absolute `.../training/__main__.py` replaced by `python -m training`."""
    return _MAIN.sub(lambda m: f"python -m {m.group(1)}", command)


def portable(record):
    """A provenance record (nested dicts and lists) with every command made portable."""
    if isinstance(record, dict):
        return {
            k: portable_command(v) if k == "command" and isinstance(v, str) else portable(v)
            for k, v in record.items()
        }
    if isinstance(record, list):
        return [portable(v) for v in record]
    return record
