"""Command line: `python -m training.motions {build, feasible, render, import-bvh, check, docs}`."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from sim_backend.skill.motion_clip import ClipError, load_clip, save_clip
from training.motions.build import DEFAULT_OUT, BuildError, build_clip, build_library, library_entries
from training.motions.bvh import BvhError, load_bvh
from training.motions.quality import clip_quality, quality_failures
from training.motions.render import write_contact_sheet, write_video
from training.motions.retarget import BoneMap, retarget

DOCS_DIR = Path(__file__).resolve().parents[2] / "docs" / "motions"
# The variation shown in the docs for each skill: nominal height, and the first side/depth/tempo.
DOC_VARIATION = 8
DOC_FOOTWORK = ("split_step", "shuffle_right", "crossover_right")


def _build(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    manifest = build_library(args.out, log=print)
    s = manifest["summary"]
    print(json.dumps({k: v for k, v in s.items()}, indent=1))
    print(f"build time {time.perf_counter() - start:.1f} s")
    return 0


def _feasible(args: argparse.Namespace) -> int:
    from training.motions.feasible import build_feasible  # MuJoCo's QP solver only for this command

    manifest = build_feasible(
        args.source, args.out, args.only, args.jobs, log=lambda s: print(s, flush=True), keep=args.keep
    )
    print(json.dumps(manifest["summary"], indent=1))
    print(f"build time {manifest['build_s']:.1f} s")
    return 0


def _render(args: argparse.Namespace) -> int:
    clip = load_clip(args.clip)
    if args.sheet:
        print(write_contact_sheet(clip, args.sheet, cameras=args.cameras.split(",")))
    if args.video:
        print(write_video(clip, args.video, camera=args.cameras.split(",")[0]))
    return 0


def _import_bvh(args: argparse.Namespace) -> int:
    clip = retarget(
        load_bvh(args.file), BoneMap.load(args.map), args.skill, args.contact_frame, str(args.file)
    )
    out = Path(args.out) if args.out else Path(args.file).with_suffix(".npz")
    save_clip(clip, out)
    q = clip_quality(clip)
    print(f"wrote {out}: {clip.n_frames} frames, {clip.skill}; quality {json.dumps(q.as_dict())}")
    return 0


def _check(args: argparse.Namespace) -> int:
    bad = 0
    for path in args.clips:
        clip = load_clip(path)
        problems = quality_failures(clip, clip_quality(clip))
        bad += bool(problems)
        print(f"{path}: {'ok' if not problems else '; '.join(problems)}")
    return 1 if bad else 0


def _docs(args: argparse.Namespace) -> int:
    """Contact sheets of one variation per skill and of the footwork, from the shipped library's generators."""
    out = Path(args.out)
    entries = {e.name: e for e in library_entries()}
    names = [n for n in entries if n.endswith(f"_{DOC_VARIATION:02d}")] + list(DOC_FOOTWORK)
    for name in names:
        clip = build_clip(entries[name])
        cams = ("side", "front") if clip.contact_frame >= 0 else ("side", "back")
        print(write_contact_sheet(clip, out / f"{clip.skill}.png", cameras=cams))
    if args.video:
        clip = build_clip(entries[names[0]])
        print(write_video(clip, out / f"{clip.skill}.gif"))
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m training.motions", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="regenerate the whole library into presets/motions/ with a manifest")
    b.add_argument("--out", type=Path, default=DEFAULT_OUT)
    b.set_defaults(run=_build)
    f = sub.add_parser(
        "feasible",
        help="replay every stroke clip on the whole-body controller and keep what the body did (the feasible library)",
    )
    f.add_argument("--source", type=Path, default=DEFAULT_OUT)
    f.add_argument("--out", type=Path, default=DEFAULT_OUT.parent / "motions_feasible")
    f.add_argument("--only", nargs="*", help="clip names (default: every stroke clip)")
    f.add_argument("--jobs", type=int, default=2)
    f.add_argument(
        "--keep",
        action="store_true",
        help="keep the clips --out already has (not filtered again) and add only the sources it has not tried",
    )
    f.set_defaults(run=_feasible)
    r = sub.add_parser("render", help="render a clip to a contact-sheet PNG and/or an animated GIF")
    r.add_argument("clip", type=Path)
    r.add_argument("--sheet", type=Path)
    r.add_argument("--video", type=Path, help="animated GIF")
    r.add_argument("--cameras", default="side,front", help="comma-separated: side, front, back")
    r.set_defaults(run=_render)
    i = sub.add_parser("import-bvh", help="retarget a BVH clip onto the humanoid and write a clip")
    i.add_argument("file", type=Path)
    i.add_argument("--skill", required=True)
    i.add_argument("--map", required=True, type=Path, help="JSON bone map (docs/motions.md)")
    i.add_argument("--out", type=Path)
    i.add_argument("--contact-frame", type=int, help="BVH frame of paddle contact (default: fastest hand)")
    i.set_defaults(run=_import_bvh)
    c = sub.add_parser("check", help="load clips and report their quality")
    c.add_argument("clips", nargs="+", type=Path)
    c.set_defaults(run=_check)
    d = sub.add_parser("docs", help="write the contact sheets shown in docs/motions.md")
    d.add_argument("--out", type=Path, default=DOCS_DIR)
    d.add_argument("--video", action="store_true", help="also an animated GIF of the first skill")
    d.set_defaults(run=_docs)
    args = p.parse_args(argv)
    try:
        return args.run(args)
    except (BuildError, BvhError, ClipError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
