"""`python -m training smoke [--samples N] [--out DIR]`: train the floating-reach smoke task with PPO."""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
from pathlib import Path

from training.export import export_actor
from training.rl.config import PPOConfig, RunConfig
from training.rl.runner import OnPolicyRunner
from training.tasks.reach import ACTION_SPEC, OBS_SPEC, FloatingReach

SMOKE_PPO = PPOConfig(
    hidden_sizes=(64, 64), action_std=0.3, learning_rate=1e-3, minibatch_size=512, steps_per_env=32
)


def _commit() -> str:
    out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def smoke(samples: int, out: Path, n_envs: int = 32, seed: int = 0, quiet: bool = False) -> dict:
    """Train, export the bundle, and return first/last reward per step."""
    env = FloatingReach(n_envs, seed=seed)
    config = RunConfig(total_samples=samples, checkpoint_every_updates=10, seed=seed, ppo=SMOKE_PPO)
    runner = OnPolicyRunner(env, config, out, quiet=quiet)
    history = runner.train()
    manifest = {
        "name": "floating_reach_smoke",
        "kind": "test",
        "skill": None,
        "control_hz": 30.0,
        "provenance": {
            "command": " ".join(sys.argv),
            "config": runner.config.ppo.to_dict(),
            "commit": _commit(),
            "samples": runner.samples,
            "wall_clock_s": runner.wall_s,
        },
    }
    export_actor(
        out / "floating_reach_smoke.npz", runner.policy, runner.normalizer, OBS_SPEC, ACTION_SPEC, manifest
    )
    rewards = [h["reward_per_step"] for h in history]
    return {
        "first": rewards[0] if rewards else None,
        "last": rewards[-1] if rewards else None,
        "updates": len(history),
    }


def _overrides(pairs: list[str], config):
    """`key=value` settings on top of a config dataclass, `env.key=value` for a nested one; values parsed as JSON."""
    from dataclasses import fields, is_dataclass, replace

    nested: dict[str, list[str]] = {}
    changes = {}
    names = {f.name: f for f in fields(config)}
    for pair in pairs:
        key, _, value = pair.partition("=")
        head, dot, rest = key.partition(".")
        if head not in names or (dot and not is_dataclass(getattr(config, head))):
            raise SystemExit(f"error: --set {key}: unknown setting; known: {', '.join(sorted(names))}")
        if dot:
            nested.setdefault(head, []).append(f"{rest}={value}")
            continue
        parsed = json.loads(value)
        changes[key] = tuple(parsed) if isinstance(parsed, list) else parsed
    for head, sub in nested.items():
        changes[head] = _overrides(sub, getattr(config, head))
    return replace(config, **changes)


def imitate(
    skill: str,
    samples: int,
    out: Path,
    n_envs: int,
    seed: int,
    motions: Path,
    overrides: list[str] = (),
    init: Path | None = None,
) -> dict:
    """Train the latent-conditioned imitation policy of `skill` ("universal": every skill's clips);
    `init`: a new run starts from this tracking bundle's actor (a resumed run ignores it)."""
    from sim_backend.io.motion_clip import load_clip
    from sim_backend.skill.bundle import Segment, Spec
    from training.imitation.env import ACTION_SPEC
    from training.imitation.env import OBS_SPEC as IMITATION_OBS
    from training.imitation.learner import ImitationLearner, ImitationLearnerConfig

    pattern = "*.npz" if skill == "universal" else f"{skill}_*.npz"
    paths = sorted(p for p in motions.glob(pattern) if skill != "universal" or not p.name.startswith("ready"))
    if not paths:
        raise SystemExit(f"error: no clips matching {pattern!r} in {motions}")
    clips = [load_clip(p) for p in paths]
    config = _overrides(
        list(overrides), ImitationLearnerConfig(n_envs=n_envs, total_samples=samples, seed=seed)
    )
    learner = ImitationLearner(clips, config, out)
    launch = {"command": " ".join(sys.argv), "commit": _commit(), "from_samples": learner.samples}
    if init is not None:
        if learner.samples:
            print(f"{out}: resuming from its checkpoint; --init {init} ignored", file=sys.stderr)
        else:
            learner.init_from_bundle(init)
            launch["init"] = {
                "bundle": str(init),
                "sha256": hashlib.sha256(Path(init).read_bytes()).hexdigest(),
            }
    launches = out / "launches.jsonl"
    if learner.samples < config.total_samples:
        with open(launches, "a") as f:
            f.write(json.dumps(launch) + "\n")
    history = learner.train()
    obs_spec = Spec((*IMITATION_OBS.segments, Segment("latent", config.latent_size)))
    manifest = {
        "name": f"imitation_{skill}",
        "kind": "imitation",
        "skill": None if skill == "universal" else skill,
        "control_hz": config.env.control_hz,
        "action_scale_rad": config.env.action_scale_rad,
        "velocity_feedforward": config.env.velocity_feedforward,
        "latent_size": config.latent_size,
        "provenance": {
            "command": " ".join(sys.argv),
            # Every training launch on this run directory (a run resumed from checkpoints has several).
            "launches": [json.loads(line) for line in launches.read_text().splitlines()]
            if launches.exists()
            else [],
            "config": json.loads(json.dumps(config, default=lambda o: getattr(o, "__dict__", str(o)))),
            "commit": _commit(),
            "samples": learner.samples,
            "wall_clock_s": learner.wall_s,
            "clips": [p.name for p in paths],
        },
    }
    export_actor(
        out / f"imitation_{skill}.npz", learner.policy, _with_latent(learner), obs_spec, ACTION_SPEC, manifest
    )
    last = history[-1] if history else {}
    return {
        k: last.get(k) for k in ("samples", "wall_s", "tracking_reward", "style_reward", "encoder_reward")
    }


def _bandit(
    balls: int, tracker: Path, out: Path, seed: int, learner_cls, config_cls, export, bundle: str, **extra
) -> dict:
    """Train (or, with balls=0, just export) a one-decision-per-ball learner on top of `tracker`."""
    from dataclasses import replace

    from sim_backend.skill.loaders import load_controller
    from training.rl.checkpoint import saved_config

    config = config_cls(**{"seed": seed, "balls_per_update": min(512, max(balls, 32)), **extra})
    saved = saved_config(out / "checkpoint.pt")
    if saved is not None:
        # A run resumes (or is exported) with the settings it was started with, and only with those.
        for k, v in extra.items():
            started = saved.get(k, getattr(config_cls(), k))
            same_file = isinstance(v, str) and v and started and Path(started).resolve() == Path(v).resolve()
            if started != v and not same_file:
                raise SystemExit(
                    f"error: {out} was started with {k}={started!r}, not {v!r}; use another --out"
                )
        config = config_cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in saved.items()})
    learner = learner_cls(load_controller(tracker), config, out)
    history = []
    if balls > learner.balls:
        learner.config = replace(learner.config, total_balls=balls)
        history = learner.train()
    path = export(learner, out / bundle, tracker, " ".join(sys.argv), _commit())
    last = history[-1] if history else {}
    return {"bundle": str(path), "balls": learner.balls, "reward": last.get("reward")}


def ball_control(balls: int, tracker: Path, out: Path, seed: int, settings: list[str] = ()) -> dict:
    """Train (or, with balls=0, just export) the ball-control residual of `tracker`; bundle in `out`.
    `settings`: `key=value` BallControlConfig settings (a resumed run must be given the same)."""
    from dataclasses import asdict

    from training.ball_control import BallControlConfig, BallControlLearner, export_ball_control

    default = BallControlConfig()
    changed = asdict(_overrides(list(settings), default))
    extra = {
        k: v for k, v in changed.items() if v != getattr(default, k) and k not in ("seed", "total_balls")
    }
    return _bandit(balls, tracker, out, seed, BallControlLearner, BallControlConfig, export_ball_control,
                   "ball_control.npz", **extra)  # fmt: skip


def mixer(balls: int, tracker: Path, out: Path, seed: int, ball_control: Path | None = None) -> dict:
    """Train (or, with balls=0, just export) the mixer on top of `tracker` and the ball-control residual
    `ball_control` (None: the analytic ball control alone); bundle in `out`."""
    from sim_backend.skill.bundle import BundleError
    from sim_backend.skill.loaders import load_ball_control
    from training.mixer import MixerConfig, MixerLearner, export_mixer

    residual = ""
    if ball_control is not None:
        if not ball_control.exists():
            raise BundleError(f"{ball_control}: no ball-control bundle there")
        if load_ball_control(tracker, ball_control) is None:
            raise BundleError(f"{ball_control}: a ball control trained with another tracker than {tracker}")
        residual = str(ball_control)
    return _bandit(balls, tracker, out, seed, MixerLearner, MixerConfig, export_mixer, "mixer.npz",
                   ball_control=residual)  # fmt: skip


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
    from sim_backend.io.motion_clip import load_clip
    from sim_backend.skill.bundle import BundleError
    from sim_backend.skill.loaders import (
        DEFAULT_CONTROLLER,
        DEFAULT_MIXER,
        load_ball_control,
        load_controller,
        load_mixer,
    )
    from sim_backend.skill.reference import StrokeLibrary
    from training.evaluation.metrics import TestDiscriminators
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

    if balls < 1 or hard_balls < 1:
        raise SystemExit("error: --balls and --hard-balls must be at least 1")
    library = StrokeLibrary.load(motions)
    clips = [
        load_clip(motions / e["file"]) for e in json.loads((motions / "manifest.json").read_text())["clips"]
    ]
    # (name, tracker, ball control, mixer, skills, transition)
    rows: list[tuple] = []
    for pair in controllers:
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
    if jobs < 1:
        raise SystemExit("error: --jobs must be at least 1")
    disc = TestDiscriminators(clips)  # (fitted on the clips alone: the same for every row)
    if jobs > 1:
        for r in rows:  # measured here once, not in every forked row
            tracking_precision(r[1], clips)

    def row(i: int) -> dict:
        name, policy, ball, mixer, skills, transition = rows[i]
        print(f"evaluating {name} on {balls} + {hard_balls} balls", file=sys.stderr, flush=True)
        return evaluate_controller(
            name, policy, library, clips, balls, hard_balls, seed, ball, mixer, skills, transition, disc
        )

    results = _in_processes(row, len(rows), jobs)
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


def _in_processes(task, n: int, jobs: int) -> list:
    """[task(0), ..., task(n - 1)], run in up to `jobs` forked processes (each inherits what `task`
    closes over, so nothing but the index and the result is pickled); in this process when `jobs` is 1."""
    if jobs <= 1 or n <= 1:
        return [task(i) for i in range(n)]
    import multiprocessing

    global _TASK
    _TASK = task
    try:
        with multiprocessing.get_context("fork").Pool(min(jobs, n)) as pool:
            return pool.map(_run_task, range(n), chunksize=1)
    finally:
        _TASK = None


_TASK = None


def _run_task(i: int):
    return _TASK(i)


def _with_latent(learner):
    """The learner's normaliser extended over the latent (mean 0, std 1): the bundle's input is [obs, z]."""
    import torch

    from training.rl.normalizer import RunningNormalizer

    n = learner.normalizer
    size = learner.config.latent_size
    ext = RunningNormalizer(len(n.mean) + size, n.clip, n.epsilon)
    with torch.no_grad():
        ext.mean.copy_(torch.cat([n.mean.cpu(), torch.zeros(size, dtype=torch.float64)]))
        ext.var.copy_(torch.cat([n.var.cpu(), torch.full((size,), 1.0 - n.epsilon, dtype=torch.float64)]))
    return ext


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m training")
    sub = parser.add_subparsers(dest="command", required=True)
    im = sub.add_parser("imitate", help="train a latent-conditioned imitation policy on reference clips")
    im.add_argument("--skill", default="universal", help="a skill name, or universal (all stroke clips)")
    im.add_argument("--samples", type=int, default=2_000_000)
    im.add_argument("--out", default="runs/imitation")
    im.add_argument("--envs", type=int, default=64)
    im.add_argument("--seed", type=int, default=0)
    im.add_argument("--motions", default="presets/motions")
    im.add_argument("--init", default=None, help="a new run starts from this tracking bundle's actor")
    im.add_argument(
        "--set", nargs="*", default=[], metavar="KEY=VALUE", help="ImitationLearnerConfig settings"
    )
    bc = sub.add_parser(
        "ball-control", help="learn the ball-control residual in the drill (PPO, one step per ball)"
    )
    bc.add_argument(
        "--balls", type=int, default=12_288, help="balls to train on (0: export the run's checkpoint)"
    )
    bc.add_argument("--tracker", default="presets/controllers/tracker.npz")
    bc.add_argument("--out", default="runs/ball_control")
    bc.add_argument("--seed", type=int, default=0)
    bc.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="BallControlConfig settings")
    sl = sub.add_parser(
        "skill-level",
        help="the whole skill level from scratch in resumable stages (tracker, ball control, mixer, evaluation)",
    )
    sl.add_argument("--out", default="runs/skill_level")
    sl.add_argument("--clip-samples", type=int, default=4_000_000)
    sl.add_argument("--sequence-samples", type=int, default=2_000_000)
    sl.add_argument("--balls", type=int, default=12_288, help="ball-control training balls")
    sl.add_argument("--mixer-balls", type=int, default=12_288)
    sl.add_argument("--eval-balls", type=int, default=1000)
    sl.add_argument("--envs", type=int, default=64)
    sl.add_argument(
        "--install", action="store_true", help="copy the bundles and the report into presets/ and docs/"
    )
    mx = sub.add_parser(
        "mixer",
        help="learn the mixer (joint-wise blend of the commanded and the universal stroke) in the drill",
    )
    mx.add_argument(
        "--balls", type=int, default=12_288, help="balls to train on (0: export the run's checkpoint)"
    )
    mx.add_argument("--tracker", default="presets/controllers/tracker.npz")
    mx.add_argument(
        "--ball-control",
        default=None,
        help="the residual to learn over ('none': the analytic ball control alone; default: the shipped "
        "one where it was trained with --tracker, else none)",
    )
    mx.add_argument("--out", default="runs/mixer")
    mx.add_argument("--seed", type=int, default=0)
    ev = sub.add_parser(
        "evaluate-skills",
        help="the skill level's drill and metrics -> docs/results/skills.md and skills.json",
    )
    ev.add_argument(
        "--controller", action="append", default=[], metavar="NAME=TRACKER[+BALL_CONTROL]",
        help="a tracking bundle, optionally with a ball-control bundle, to evaluate (repeatable); default: the "
        "shipped tracker with and without the shipped ball control",
    )  # fmt: skip
    ev.add_argument("--tracker", default=None, help="the default rows' tracker (default: the shipped one)")
    ev.add_argument("--ball-control", default=None, help="the default rows' ball-control residual")
    ev.add_argument(
        "--mixer", default=None, help="the default rows' mixer (default: the shipped one, if any)"
    )
    ev.add_argument("--no-sheets", action="store_true", help="skip the stroke and rally contact sheets")
    ev.add_argument("--balls", type=int, default=1000, help="balls from the training distribution")
    ev.add_argument("--hard-balls", type=int, default=1000, help="balls from the hard distribution")
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--jobs", type=int, default=1, help="rows evaluated at once, one process each")
    ev.add_argument("--out", default="docs/results")
    ev.add_argument("--motions", default="presets/motions")
    s = sub.add_parser("smoke", help="PPO on the floating-reach task; shows that learning happens")
    s.add_argument("--samples", type=int, default=60_000)
    s.add_argument("--out", default="runs/smoke")
    s.add_argument("--envs", type=int, default=32)
    s.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.command == "skill-level":
        from training.pipeline import skill_level

        result = skill_level(Path(args.out), args.clip_samples, args.sequence_samples, args.balls, args.eval_balls,
                             args.install, envs=args.envs, mixer_balls=args.mixer_balls)  # fmt: skip
        print(json.dumps(result, default=str))
    elif args.command == "ball-control":
        print(json.dumps(ball_control(args.balls, Path(args.tracker), Path(args.out), args.seed, args.set)))
    elif args.command == "mixer":
        from sim_backend.skill.loaders import DEFAULT_BALL_CONTROL, load_ball_control

        if args.ball_control is None:
            tied = DEFAULT_BALL_CONTROL.exists() and load_ball_control(args.tracker, DEFAULT_BALL_CONTROL)
            residual = DEFAULT_BALL_CONTROL if tied else None
        else:
            residual = None if args.ball_control == "none" else Path(args.ball_control)
        print(json.dumps(mixer(args.balls, Path(args.tracker), Path(args.out), args.seed, residual)))
    elif args.command == "evaluate-skills":
        opt = {k: Path(v) if v else None for k, v in (("tracker", args.tracker), ("ball_control", args.ball_control),
                                                      ("mixer", args.mixer))}  # fmt: skip
        result = evaluate_skills(args.controller, args.balls, args.hard_balls, args.seed, Path(args.out),
                                 Path(args.motions), **opt, sheets=not args.no_sheets, jobs=args.jobs)  # fmt: skip
        print(json.dumps(result))
    elif args.command == "smoke":
        print(json.dumps(smoke(args.samples, Path(args.out), args.envs, args.seed)))
    elif args.command == "imitate":
        print(
            json.dumps(
                imitate(
                    args.skill,
                    args.samples,
                    Path(args.out),
                    args.envs,
                    args.seed,
                    Path(args.motions),
                    args.set,
                    Path(args.init) if args.init else None,
                )
            )
        )


if __name__ == "__main__":
    main()
