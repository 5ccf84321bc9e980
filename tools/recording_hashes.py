"""Hash the recordings of a few fixed simulations, to show that a refactor left behaviour unchanged.

`python tools/recording_hashes.py` prints one line per case (floating match, humanoid match, shot list,
rally, humanoid rally): a sha256 of every recorded array, of the events and of the meta without its
timestamp and library versions. `--out FILE` writes them as JSON; `--check FILE` compares with an
earlier run and exits 1 naming every case that differs. It runs the CLI (`python -m sim_backend
simulate`), the one entry point a refactor must keep, so the same script works on either side of it.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

SHOTS = {
    "shots": [
        {"player": 0, "skill": "forehand_drive", "target": [1.0, 0.3]},
        {"player": 1, "skill": "backhand_push", "target": [-0.8, -0.2]},
        {"player": None, "skill": "forehand_push", "target": [0.9, 0.0]},
    ]
}

CASES = {
    "floating_match": ["--mode", "match", "--points", "11", "--seed", "3", "--players", "floating,floating"],
    "humanoid_match": [
        "--mode",
        "match",
        "--points",
        "3",
        "--seed",
        "1",
        "--players",
        "humanoid,floating",
        "--first-server",
        "1",
    ],
    "shot_list": [
        "--mode",
        "match",
        "--points",
        "4",
        "--seed",
        "5",
        "--players",
        "floating,floating",
        "--shots",
        "{shots}",
    ],
    "rally": ["--mode", "rally", "--points", "20", "--seed", "0", "--players", "floating,floating"],
    "humanoid_rally": ["--mode", "rally", "--points", "2", "--seed", "11", "--players", "humanoid,humanoid"],
}

# Meta entries that differ between any two runs (a clock) or machines (versions), not with behaviour.
VOLATILE_META = ("created_utc", "versions", "created")


def _canonical_meta(meta: dict) -> dict:
    meta = {k: v for k, v in meta.items() if k not in VOLATILE_META}
    settings = meta.get("settings")
    if isinstance(settings, dict):
        for player in settings.get("players", []):
            # A player's strategy is a settings field added by the layout change; its default plays as before.
            player.pop("strategy", None)
            # A person's pose file (issue 17): empty for every other kind, which plays as before.
            if player.get("poses") == "":
                del player["poses"]
    return meta


def recording_digest(path: Path) -> str:
    """sha256 over every array of a recording archive (sorted by name), events and the canonical meta."""
    h = hashlib.sha256()
    with np.load(path, allow_pickle=False) as npz:
        for name in sorted(npz.files):
            value = npz[name]
            if name == "meta":
                text = json.dumps(_canonical_meta(json.loads(str(value))), sort_keys=True)
                h.update(b"meta" + text.encode())
            elif name == "events":
                h.update(b"events" + json.dumps(json.loads(str(value)), sort_keys=True).encode())
            else:
                h.update(name.encode() + str(value.dtype).encode() + str(value.shape).encode())
                h.update(np.ascontiguousarray(value).tobytes())
    return h.hexdigest()


def run_cases(names: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        shots = Path(tmp) / "shots.json"
        shots.write_text(json.dumps(SHOTS))
        for name in names:
            rec = Path(tmp) / f"{name}.npz"
            args = [a.replace("{shots}", str(shots)) for a in CASES[name]]
            cmd = [sys.executable, "-m", "sim_backend", "simulate", *args, "--out", str(rec), "--quiet"]
            subprocess.run(cmd, cwd=REPO, check=True, stdout=subprocess.DEVNULL)
            out[name] = recording_digest(rec)
            print(f"{name:16s} {out[name]}", flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="write the hashes as JSON")
    ap.add_argument("--check", type=Path, help="compare with hashes written earlier by --out")
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated case names")
    args = ap.parse_args(argv)
    hashes = run_cases(args.cases.split(","))
    if args.out:
        args.out.write_text(json.dumps(hashes, indent=2) + "\n")
    if args.check:
        before = json.loads(args.check.read_text())
        differ = [n for n, v in hashes.items() if before.get(n) != v]
        if differ:
            print("differ: " + ", ".join(differ))
            return 1
        print(f"all {len(hashes)} recordings identical")
    return 0


if __name__ == "__main__":
    sys.exit(main())
