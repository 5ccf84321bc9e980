"""Command line: `python -m sim_backend simulate | export-usd | info | preview | demo`."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from sim_backend.io.recording import RecordingError, load_recording, save_recording
from sim_backend.settings import DEFAULT_TOSS_HEIGHT_M, MatchSettings, PlayerSpec, SettingsError, load_shots
from sim_backend.strategy.registry import DEFAULT_STRATEGY, STRATEGIES


class ProgressBar:
    """A one-line progress bar on stderr (silent when stderr is not a terminal, except at the end)."""

    def __init__(self, label: str, enabled: bool = True) -> None:
        self.label = label
        self.enabled = enabled
        self.start = time.monotonic()
        self.tty = sys.stderr.isatty()
        self.last = 0.0

    def __call__(self, fraction: float, text: str) -> bool:
        now = time.monotonic()
        if self.enabled and self.tty and (now - self.last > 0.1 or fraction >= 1.0):
            self.last = now
            width = 30
            filled = int(width * min(max(fraction, 0.0), 1.0))
            elapsed = now - self.start
            eta = elapsed * (1 - fraction) / fraction if fraction > 0 else 0.0
            bar = "#" * filled + "-" * (width - filled)
            sys.stderr.write(
                f"\r{self.label} [{bar}] {fraction * 100:5.1f}% {text}  {elapsed:5.1f}s, ~{eta:4.0f}s left "
            )
            sys.stderr.flush()
        return False

    def done(self, text: str) -> None:
        if self.enabled:
            if self.tty:
                sys.stderr.write("\n")
            sys.stderr.write(f"{self.label}: {text} in {time.monotonic() - self.start:.1f} s\n")


def _pair(text: str, option: str, example: str) -> list[str]:
    items = [k.strip() for k in text.split(",")]
    if len(items) != 2:
        raise SettingsError(f"{option} needs two names separated by a comma (e.g. {example}), got {text!r}")
    return items


def _person_poses(kinds: list[str], poses: str | None) -> list[str]:
    """Each player's pose file: `--person-poses` names one per person (comma-separated for two)."""
    persons = [i for i, kind in enumerate(kinds) if kind == "person"]
    files = [p.strip() for p in poses.split(",")] if poses else []
    if persons and not files:
        raise SettingsError("--players has a person: give their paddle's poses with --person-poses FILE")
    if files and not persons:
        raise SettingsError("--person-poses: no player is a person (e.g. --players floating,person)")
    if len(files) != len(persons):
        raise SettingsError(f"--person-poses: {len(persons)} persons play, got {len(files)} files")
    out = [""] * len(kinds)
    for i, path in zip(persons, files, strict=True):
        out[i] = path
    return out


def _players(
    text: str,
    controller: str = "",
    strategies: str | None = None,
    limits: str | None = None,
    person_poses: str | None = None,
) -> tuple[PlayerSpec, PlayerSpec]:
    kinds = _pair(text, "--players", "floating,floating")
    chosen = _pair(strategies, "--strategies", "shots,random") if strategies else [DEFAULT_STRATEGY] * 2
    limited = _pair(limits, "--limits", "human,human") if limits else ["none"] * 2
    poses = _person_poses(kinds, person_poses)
    return tuple(
        PlayerSpec(kind=kind, controller=controller, strategy=strategy, limits=lim, poses=pose_file)
        for kind, strategy, lim, pose_file in zip(kinds, chosen, limited, poses, strict=True)
    )


def _settings(args: argparse.Namespace) -> MatchSettings:
    players = _players(args.players, getattr(args, "controller", "") or "", getattr(args, "strategies", None),
                       getattr(args, "limits", None), getattr(args, "person_poses", None))  # fmt: skip
    for i, p in enumerate(players):
        p.validate(f"--players[{i}]")
    shots = load_shots(args.shots) if args.shots else ()
    return MatchSettings(
        mode=args.mode,
        points=args.points,
        n_games=args.games,
        seed=args.seed,
        players=players,
        shots=shots,
        first_server=args.first_server,
        serve_depth_m=getattr(args, "serve_depth", None),
        serve_y_m=getattr(args, "serve_y", None),
        toss_height_m=DEFAULT_TOSS_HEIGHT_M
        if getattr(args, "toss_height", None) is None
        else args.toss_height,
    )


def _check_output(path: str | Path, what: str, suffixes: tuple[str, ...] = ()) -> None:
    """Refuse an output path that can't be written before any work is done (and anything is written)."""
    path = Path(path)
    if suffixes and path.suffix not in suffixes:
        raise SettingsError(f"{what}: {str(path)!r} must end in one of {', '.join(suffixes)}")
    if not path.parent.is_dir():
        raise SettingsError(f"{what}: directory {str(path.parent)!r} does not exist")


def cmd_simulate(args: argparse.Namespace) -> int:
    from sim_backend.io.usd_export import USD_SUFFIXES
    from sim_backend.match.loop import simulate

    settings = _settings(args)
    _check_output(args.out, "--out")
    if args.usd:
        _check_output(args.usd, "--usd", USD_SUFFIXES)
    bar = ProgressBar("simulate", not args.quiet)
    rec = simulate(settings, progress=bar)
    path = save_recording(rec, args.out)
    bar.done(f"{rec.duration_s:.1f} s of play, {len(rec.events_of('point'))} points -> {path}")
    if args.usd:
        from sim_backend.io.usd_export import export_usd

        print(f"USD: {export_usd(rec, args.usd)}")
    if args.preview:
        from sim_backend.io.preview import write_contact_sheet

        print(f"preview: {write_contact_sheet(rec, args.preview)}")
    return 0


def cmd_export_usd(args: argparse.Namespace) -> int:
    from sim_backend.io.usd_export import USD_SUFFIXES, export_usd

    _check_output(args.out, "out", USD_SUFFIXES)
    rec = load_recording(args.recording)
    print(export_usd(rec, args.out))
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    from sim_backend.io.summary import format_summary, summarize

    summary = summarize(load_recording(args.recording))
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
    return 0


def cmd_preview(args: argparse.Namespace) -> int:
    from sim_backend.io.preview import write_contact_sheet

    print(write_contact_sheet(load_recording(args.recording), args.out))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job on shipped defaults: a short match, its recording, USD and a preview picture."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ns = argparse.Namespace(
        mode="match",
        points=args.points,
        games=1,
        seed=args.seed,
        players="floating,floating",
        shots=None,
        first_server=0,
        out=out / "match.npz",
        usd=out / "match.usdc",
        preview=out / "match.png",
        quiet=args.quiet,
    )
    cmd_simulate(ns)
    return cmd_info(argparse.Namespace(recording=out / "match.npz", json=False))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m sim_backend", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="simulate a rally or match and write its recording")
    sim.add_argument(
        "--mode", default="match", help="rally (cooperative rallies) or match (scored, competitive)"
    )
    sim.add_argument(
        "--points", type=int, default=5, help="rallies (rally mode) or points (match mode) to play"
    )
    sim.add_argument("--games", type=int, default=1, help="best of this many games (match mode)")
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument(
        "--players",
        default="floating,floating",
        help="two player kinds: floating, humanoid or person (a paddle following --person-poses)",
    )
    sim.add_argument(
        "--person-poses",
        help="a person's paddle poses: CSV with the header t,x,y,z,qw,qx,qy,qz or JSON with those fields "
        "(seconds of simulation time, metres, unit quaternion with the forehand face along local +z); "
        "comma-separated when both players are persons",
    )
    sim.add_argument("--shots", help="JSON shot list: skill and target per shot")
    sim.add_argument(
        "--strategies",
        "--strategy",
        dest="strategies",
        help=f"each player's strategy, comma-separated (default {DEFAULT_STRATEGY},{DEFAULT_STRATEGY}); "
        f"known: {', '.join(STRATEGIES)}, or a strategy bundle's .npz path",
    )
    sim.add_argument(
        "--limits",
        help="each floating player's limits, comma-separated: none (returns every ball it can plan) or human "
        "(a club player's reaction, footwork, reach and racket speed); default none,none",
    )
    sim.add_argument(
        "--serve-depth", type=float, help="serves land this far from the net (m); default random"
    )
    sim.add_argument(
        "--serve-y", type=float, help="... and this far to the receiver's left (m); default random"
    )
    sim.add_argument(
        "--toss-height",
        type=float,
        default=None,
        help="serve toss height above the hand (m, >= 0.16; default 2.4 m/s up: 0.294 m, as in the add-on)",
    )
    sim.add_argument(
        "--controller",
        default="",
        help="humanoids' controller: 'wbc' (the whole-body controller), a tracking bundle (default: the shipped "
        "presets/controllers/tracker.npz), or 'none' (stand still)",
    )
    sim.add_argument("--first-server", type=int, default=0)
    sim.add_argument("--out", required=True, help="recording to write (.npz)")
    sim.add_argument("--usd", help="also export the recording to this USD file")
    sim.add_argument("--preview", help="also write a contact-sheet PNG")
    sim.add_argument("--quiet", action="store_true", help="no progress bar")
    sim.set_defaults(func=cmd_simulate)

    usd = sub.add_parser(
        "export-usd", help="export a recording to USD (time-sampled transforms, z-up, metres)"
    )
    usd.add_argument("recording")
    usd.add_argument("out")
    usd.set_defaults(func=cmd_export_usd)

    info = sub.add_parser("info", help="points, rally lengths, landing errors and faults of a recording")
    info.add_argument("recording")
    info.add_argument("--json", action="store_true")
    info.set_defaults(func=cmd_info)

    prev = sub.add_parser("preview", help="render a contact sheet PNG of a recording")
    prev.add_argument("recording")
    prev.add_argument("out")
    prev.set_defaults(func=cmd_preview)

    demo = sub.add_parser("demo", help="simulate a short match into DIR: recording, USD and preview")
    demo.add_argument("--out", default="out")
    demo.add_argument("--points", type=int, default=4)
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--quiet", action="store_true")
    demo.set_defaults(func=cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (SettingsError, RecordingError, ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
