"""`python -m training smoke [--samples N] [--out DIR]`: train the floating-reach smoke task with PPO."""

from __future__ import annotations

import argparse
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
    skill: str, samples: int, out: Path, n_envs: int, seed: int, motions: Path, overrides: list[str] = ()
) -> dict:
    """Train the latent-conditioned imitation policy of `skill` ("universal": every skill's clips)."""
    from sim_backend.bundle import Segment, Spec
    from sim_backend.motion_clip import load_clip
    from training.envs.imitation import ACTION_SPEC
    from training.envs.imitation import OBS_SPEC as IMITATION_OBS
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
    launches = out / "launches.jsonl"
    if learner.samples < config.total_samples:
        with open(launches, "a") as f:
            f.write(
                json.dumps(
                    {"command": " ".join(sys.argv), "commit": _commit(), "from_samples": learner.samples}
                )
                + "\n"
            )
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


def ball_control(balls: int, tracker: Path, out: Path, seed: int) -> dict:
    """Train (or, with balls=0, just export) the ball-control residual of `tracker`; bundle in `out`."""
    from dataclasses import replace

    from sim_backend.skill_player import load_controller
    from training.ball_control import BallControlConfig, BallControlLearner, export_ball_control
    from training.rl.checkpoint import saved_config

    config = BallControlConfig(seed=seed, balls_per_update=min(512, max(balls, 32)))
    saved = saved_config(out / "checkpoint.pt")
    if saved is not None:
        # A run resumes (or is exported) with the settings it was started with.
        config = BallControlConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in saved.items()})
    learner = BallControlLearner(load_controller(tracker), config, out)
    if balls > learner.balls:
        learner.config = replace(learner.config, total_balls=balls)
        history = learner.train()
    else:
        history = []
    path = export_ball_control(learner, out / "ball_control.npz", tracker, " ".join(sys.argv), _commit())
    last = history[-1] if history else {}
    return {"bundle": str(path), "balls": learner.balls, "reward": last.get("reward")}


def mixer(balls: int, tracker: Path, out: Path, seed: int) -> dict:
    """Train (or, with balls=0, just export) the mixer on top of `tracker`; bundle in `out`."""
    from dataclasses import replace

    from sim_backend.skill_player import load_controller
    from training.mixer import MixerConfig, MixerLearner, export_mixer
    from training.rl.checkpoint import saved_config

    config = MixerConfig(seed=seed, balls_per_update=min(512, max(balls, 32)))
    saved = saved_config(out / "checkpoint.pt")
    if saved is not None:
        config = MixerConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in saved.items()})
    learner = MixerLearner(load_controller(tracker), config, out)
    history = []
    if balls > learner.balls:
        learner.config = replace(learner.config, total_balls=balls)
        history = learner.train()
    path = export_mixer(learner, out / "mixer.npz", tracker, " ".join(sys.argv), _commit())
    last = history[-1] if history else {}
    return {"bundle": str(path), "balls": learner.balls, "reward": last.get("reward")}


def humanoid_sheet(path: Path, tracker: str, points: int = 12, seeds: range = range(4, 24)) -> Path | None:
    """Matches of a floating server against a humanoid on `tracker`, seed after seed until the humanoid
    touches the ball at least twice: a contact sheet of its strokes (None if it never does)."""
    from sim_backend.match import simulate
    from sim_backend.settings import MatchSettings, PlayerSpec
    from training.evaluation.sheet import stroke_sheet

    for seed in seeds:
        rec = simulate(
            MatchSettings(
                mode="rally", points=points, seed=seed, first_server=0,
                players=(PlayerSpec("floating"), PlayerSpec("humanoid", controller=tracker)),
            )
        )  # fmt: skip
        if sum(e["kind"] == "hit" and e["player"] == 1 for e in rec.events) >= 2:
            return stroke_sheet(rec, path)
    return None


def evaluate_skills(
    controllers: list[str], balls: int, hard_balls: int, seed: int, out: Path, motions: Path
) -> dict:
    """Evaluate each `NAME=BUNDLE` (default: the shipped tracker) and write the report."""
    from sim_backend.bundle import BundleError
    from sim_backend.motion_clip import load_clip
    from sim_backend.reference import StrokeLibrary
    from sim_backend.skill_player import (
        DEFAULT_BALL_CONTROL,
        DEFAULT_CONTROLLER,
        load_ball_control,
        load_controller,
    )
    from training.evaluation.report import evaluate_controller, write_report

    if balls < 1 or hard_balls < 1:
        raise SystemExit("error: --balls and --hard-balls must be at least 1")
    pairs = controllers or (
        [f"ours={DEFAULT_CONTROLLER}+{DEFAULT_BALL_CONTROL}", f"analytic ball control={DEFAULT_CONTROLLER}"]
        if DEFAULT_BALL_CONTROL.exists()
        else [f"ours (analytic ball control)={DEFAULT_CONTROLLER}"]
    )
    library = StrokeLibrary.load(motions)
    clips = [
        load_clip(motions / e["file"]) for e in json.loads((motions / "manifest.json").read_text())["clips"]
    ]
    results = []
    for pair in pairs:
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
        print(f"evaluating {name} ({pair}) on {balls} + {hard_balls} balls", file=sys.stderr, flush=True)
        results.append(evaluate_controller(name, policy, library, clips, balls, hard_balls, seed, ball))
    notes = []
    controllers_dir = DEFAULT_CONTROLLER.parent
    if not (controllers_dir / "mixer.npz").exists():
        notes.append(
            "- No mixer is trained yet, so there is no blend-weight figure (the paper's Figure 8) and no "
            "explicit-transition (ET) baseline to set against it."
        )
    if not (controllers_dir / "baseline_universal_task.npz").exists():
        notes.append(
            "- The ASE-style baseline (one universal latent policy with a task policy on top) is not trained yet."
        )
    notes_text = ("## Not in this report\n\n" + "\n".join(notes)) if notes else ""
    js, md = write_report(results, out, notes_text)
    sheet = humanoid_sheet(out / "humanoid_strokes.png", pairs[0].partition("=")[2].partition("+")[0])
    return {
        "json": str(js),
        "markdown": str(md),
        "sheet": str(sheet),
        "results": [{k: r[k] for k in ("name", "training_balls", "hard_balls")} for r in results],
    }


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
    mx = sub.add_parser(
        "mixer",
        help="learn the mixer (joint-wise blend of the commanded and the universal stroke) in the drill",
    )
    mx.add_argument(
        "--balls", type=int, default=6144, help="balls to train on (0: export the run's checkpoint)"
    )
    mx.add_argument("--tracker", default="presets/controllers/tracker.npz")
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
    ev.add_argument("--balls", type=int, default=1000, help="balls from the training distribution")
    ev.add_argument("--hard-balls", type=int, default=1000, help="balls from the hard distribution")
    ev.add_argument("--seed", type=int, default=0)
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
                             args.install, envs=args.envs)  # fmt: skip
        print(json.dumps(result, default=str))
    elif args.command == "ball-control":
        print(json.dumps(ball_control(args.balls, Path(args.tracker), Path(args.out), args.seed)))
    elif args.command == "mixer":
        print(json.dumps(mixer(args.balls, Path(args.tracker), Path(args.out), args.seed)))
    elif args.command == "evaluate-skills":
        print(
            json.dumps(
                evaluate_skills(
                    args.controller,
                    args.balls,
                    args.hard_balls,
                    args.seed,
                    Path(args.out),
                    Path(args.motions),
                )
            )
        )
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
                )
            )
        )


if __name__ == "__main__":
    main()
