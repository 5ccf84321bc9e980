"""`python -m training evaluate-skills`: the drill and the metrics for ours and the baselines (or the
given controllers), the report, and the humanoid's stroke and rally contact sheets."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from training.commands.common import in_processes


def evaluate_skills(
    controllers: list[str],
    balls: int,
    hard_balls: int,
    seed: int,
    out: Path,
    motions: Path,
    tracker: Path | None = None,
    ball_control: Path | None = None,
    mixer: Path | None = None,
    sheets: bool = True,
    jobs: int = 1,
) -> dict:
    """Evaluate each `NAME=TRACKER[+BALL_CONTROL]`, or by default ours and the baselines on `tracker`,
    `ball_control` and `mixer` (default: the shipped ones; a residual or mixer tied to another tracker is
    left out), and write the report. With a residual, a row without it is added (the pipeline's install
    decision). `sheets`: also the stroke and rally contact sheets. `jobs`: rows evaluated at once, each
    in its own process (the drill is single-threaded; every row's balls are the same whatever `jobs`)."""
    from sim_backend.skill.bundle import BundleError
    from sim_backend.skill.loaders import (
        DEFAULT_CONTROLLER,
        DEFAULT_MIXER,
        load_ball_control,
        load_controller,
        load_mixer,
    )
    from sim_backend.skill.motion_clip import load_clip
    from sim_backend.skill.reference import StrokeLibrary
    from training.evaluation.report import (
        ROW_ANALYTIC,
        ROW_ASE,
        ROW_COMMANDED,
        ROW_ET,
        ROW_OURS,
        blend_figure,
        evaluate_controller,
        tracking_precision,
        write_report,
    )
    from training.evaluation.wbc_row import ROW_WBC, evaluate_wbc
    from training.motions.discriminators import TestDiscriminators

    if balls < 1 or hard_balls < 1:
        raise SystemExit("error: --balls and --hard-balls must be at least 1")
    library = StrokeLibrary.load(motions)
    clips = [
        load_clip(motions / e["file"]) for e in json.loads((motions / "manifest.json").read_text())["clips"]
    ]
    # (name, tracker, ball control, mixer, skills, transition)
    rows: list[tuple] = []
    for pair in controllers:
        if pair == "wbc":
            rows.append((ROW_WBC, "wbc", None, None, "commanded", "footsteps"))
            continue
        name, sep, path = pair.partition("=")
        if not sep:
            name, path = Path(pair).stem, pair
        path, plus, ball_path = path.partition("+")
        try:
            policy = load_controller(path)
            ball = None
            if plus:
                ball = load_ball_control(path, ball_path)
                if ball is None:
                    raise BundleError(f"{ball_path}: missing, or trained with another tracker than {path}")
        except BundleError as e:
            raise SystemExit(f"error: --controller {pair}: {e}") from None
        rows.append((name, policy, ball, None, "commanded", "blend"))
    if not rows:
        # Ours and the two baselines on the shipped tracker (docs/results/skills.md says what each is).
        tracker = tracker or DEFAULT_CONTROLLER
        policy = load_controller(tracker)
        ball = load_ball_control(tracker, *([ball_control] if ball_control else []))
        mix = load_mixer(
            tracker, *([mixer] if mixer else [DEFAULT_MIXER]), *([ball_control] if ball_control else [])
        )
        if mix is not None:
            rows.append((ROW_OURS, policy, ball, mix, "commanded", "blend"))
        rows += [
            (ROW_COMMANDED, policy, ball, None, "commanded", "blend"),
            (ROW_ET, policy, ball, None, "commanded", "explicit"),
            (ROW_ASE, policy, ball, None, "universal", "blend"),
        ]
        if ball is not None:
            rows.append((ROW_ANALYTIC, policy, None, None, "commanded", "blend"))
        rows.append((ROW_WBC, "wbc", None, None, "commanded", "footsteps"))
    if jobs < 1:
        raise SystemExit("error: --jobs must be at least 1")
    disc = TestDiscriminators(clips)  # (fitted on the clips alone: the same for every row)
    if jobs > 1:
        for r in rows:  # measured here once, not in every forked row
            if r[1] != "wbc":
                tracking_precision(r[1], clips)

    def row(i: int) -> dict:
        name, policy, ball, mixer, skills, transition = rows[i]
        print(f"evaluating {name} on {balls} + {hard_balls} balls", file=sys.stderr, flush=True)
        if policy == "wbc":
            return evaluate_wbc(library, clips, balls, hard_balls, seed, disc)
        return evaluate_controller(
            name, policy, library, clips, balls, hard_balls, seed, ball, mixer, skills, transition, disc
        )

    results = in_processes(row, len(rows), jobs)
    notes = [
        "- *commanded skill only*: the tracker follows the commanded skill's stroke (the analytic ball",
        "  control's choice of variation, timing, placement and aim, with the reach); one stroke blends into",
        "  the next over at least 0.25 s.",
        "- *ET*: the same, but each new stroke replaces the last at once (the paper's explicit transitions).",
        "- *ASE-style*: no per-skill experts: whichever stroke of any skill suits the ball, whatever the",
        "  command (the universal policy with a task policy on top). It runs on the same tracker; no separate",
        "  latent policy was trained, so it shows the cost of ignoring the command, not ASE's mode collapse.",
        "- Every row closes the face at 240 Hz in the last 0.1 s before a contact (the face loop,",
        "  docs/decisions.md).",
    ]
    if any(r[3] is not None for r in rows):
        notes += [
            "- *ours*: the commanded stroke and the universal one tracked side by side, PD targets blended",
            "  joint by joint by the learned mixer (Eq. 8); its blend weights are in mixer_blend.png.",
        ]
    else:
        notes.append(
            "- No mixer is installed (presets/controllers/mixer.npz), so there is no blend-weight figure."
        )
    notes_text = "## What the rows are\n\n" + "\n".join(notes)
    js, md = write_report(results, out, notes_text)
    figure = None
    for r in results:
        if r["training_balls"].get("mixer_actions"):
            acts = r["training_balls"]["mixer_actions"]
            figure = blend_figure(acts, out / "mixer_blend.png",
                                  f"mixer blend weights (phi = 1: universal), mean over {len(acts)} balls")  # fmt: skip
    for r in results:  # (the figure has them; the printed summary need not)
        for key in ("training_balls", "hard_balls"):
            r[key].pop("mixer_actions", None)
    sheet = rally = None
    if sheets:
        sheet = humanoid_sheet(out / "humanoid_strokes.png", str(tracker or DEFAULT_CONTROLLER))
        rally = rally_sheet(out / "humanoid_rally.png", str(tracker or DEFAULT_CONTROLLER))
    return {
        "json": str(js),
        "markdown": str(md),
        "sheet": str(sheet),
        "rally_sheet": str(rally),
        "blend_figure": str(figure),
        "results": [{k: r[k] for k in ("name", "training_balls", "hard_balls")} for r in results],
    }


def humanoid_sheet(path: Path, tracker: str, points: int = 12, seeds: range = range(4, 24)) -> Path | None:
    """Matches of a floating server against a humanoid on `tracker`, seed after seed until the humanoid
    returns the ball at least three times: a contact sheet of its strokes (None if it never does). The
    humanoid's shots are listed, every skill in turn, so that the sheet shows them all rather than the
    pushes a humanoid plays in a rally of its own choosing."""
    from sim_backend.match.loop import simulate
    from sim_backend.settings import MatchSettings, PlayerSpec, Shot
    from sim_backend.skill.catalog import SKILLS
    from training.evaluation.sheet import stroke_sheet

    shots = tuple(Shot(skill, (-0.8, 0.0), 1) for _ in range(points) for skill in SKILLS)
    for seed in seeds:
        rec = simulate(
            MatchSettings(
                mode="rally", points=points, seed=seed, first_server=0, shots=shots,
                players=(PlayerSpec("floating"), PlayerSpec("humanoid", controller=tracker)),
            )
        )  # fmt: skip
        if (
            sum(e["kind"] == "hit" and e["player"] == 1 and e.get("skill") is not None for e in rec.events)
            >= 3
        ):
            return stroke_sheet(rec, path)  # (three returns; the humanoid's serves have no skill)
    return None


def rally_sheet(path: Path, tracker: str = "", points: int = 6, seeds: range = range(0, 12)) -> Path | None:
    """Rallies between two humanoids on the shipped controllers: the seed whose recording has the most
    humanoid paddle contacts (serves and returns), as a contact sheet (None if none touches the ball)."""
    from sim_backend.match.loop import simulate
    from sim_backend.settings import MatchSettings, PlayerSpec
    from training.evaluation.sheet import stroke_sheet

    best = None
    for seed in seeds:
        rec = simulate(
            MatchSettings(mode="rally", points=points, seed=seed,
                          players=(PlayerSpec("humanoid", controller=tracker), PlayerSpec("humanoid", controller=tracker)))
        )  # fmt: skip
        returns = sum(e["kind"] == "hit" for e in rec.events)
        if best is None or returns > best[0]:
            best = (returns, rec)
    if best is None or best[0] == 0:
        return None
    return stroke_sheet(best[1], path)
