"""`python -m training COMMAND`: the training command line. Arguments are parsed here; the commands'
bodies are in training.commands."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from training.commands.bandits import ball_control, mixer
from training.commands.evaluate import evaluate_skills
from training.commands.imitate import imitate
from training.commands.smoke import smoke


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
        help="a tracking bundle, optionally with a ball-control bundle, to evaluate (repeatable), or wbc (the "
        "whole-body controller); default: the shipped tracker's rows and the whole-body controller's",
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
    st = sub.add_parser(
        "strategy", help="learn a strategy CVAE by iterative behaviour cloning (paper Algorithm 1)"
    )
    st.add_argument("--goal", default="competitive", help="competitive or cooperative")
    st.add_argument(
        "--opponent",
        default="random",
        help="random, human-like, person-stand-in (a scripted person), or a strategy bundle path",
    )
    st.add_argument("--players", default="floating", help="floating (with human limits) or humanoid")
    st.add_argument(
        "--iterations", type=int, default=5, help="fits after the random-action (or --init) iteration"
    )
    st.add_argument("--init", default="", help="a strategy bundle to fine-tune: it plays iteration 0 instead of "
                    "random actions (against a person: --opponent person-stand-in)")  # fmt: skip
    st.add_argument("--points", type=int, default=1500, help="points (or rallies) played per iteration")
    st.add_argument(
        "--credit",
        type=float,
        default=0.7,
        help="competitive: weight credit**k for a won point's shot k shots before its last (1: all alike)",
    )
    st.add_argument("--jobs", type=int, default=2)
    st.add_argument("--seed", type=int, default=0)
    st.add_argument("--out", default="runs/strategy")
    sr = sub.add_parser("strategy-rl", help="the PPO strategy baseline over the same observation and action")
    sr.add_argument("--goal", default="competitive", help="competitive or cooperative")
    sr.add_argument("--opponent", default="random", help="random, human-like, or a strategy bundle path")
    sr.add_argument("--players", default="floating")
    sr.add_argument("--iterations", type=int, default=6, help="collections, each followed by a PPO update")
    sr.add_argument("--points", type=int, default=1500, help="points (or rallies) per iteration")
    sr.add_argument("--jobs", type=int, default=2)
    sr.add_argument("--seed", type=int, default=0)
    sr.add_argument("--out", default="runs/strategy_rl")
    fp = sub.add_parser(
        "strategy-from-plays", help="fit a strategy on recorded play against a person (its decisions)"
    )
    fp.add_argument("recordings", nargs="+", help="recordings of matches with a person player")
    fp.add_argument(
        "--goal", default="competitive", help="competitive (points won) or cooperative (shots returned)"
    )
    fp.add_argument("--seed", type=int, default=0)
    fp.add_argument("--out", default="runs/strategy_from_plays")
    ep = sub.add_parser(
        "evaluate-person", help="Table 5: policies against the scripted person -> docs/results/person.md"
    )
    ep.add_argument("--policy", action="append", default=[], metavar="NAME=STRATEGY",
                    help="a row (repeatable): initial, competitive, cooperative (bundles or strategy names)")  # fmt: skip
    ep.add_argument(
        "--run", action="append", default=[], metavar="NAME=COMMAND", help="a fine-tuning run to name"
    )
    ep.add_argument("--points", type=int, default=1000, help="match points per row")
    ep.add_argument("--rallies", type=int, default=300, help="cooperative rallies per row")
    ep.add_argument("--jobs", type=int, default=2)
    ep.add_argument("--out", default="docs/results")
    es = sub.add_parser(
        "evaluate-strategy", help="strategy tables and figures -> docs/results/strategy.md and strategy.json"
    )
    es.add_argument("--competitive", action="append", default=[], metavar="NAME=STRATEGY",
                    help="a competitive row: a strategy name or bundle (repeatable); default: the shipped "
                    "learned one, RL where shipped, random and human-like")  # fmt: skip
    es.add_argument(
        "--cooperative",
        action="append",
        default=[],
        metavar="NAME=STRATEGY",
        help="a cooperative row (repeatable); default: the shipped learned one and random",
    )
    es.add_argument("--opponents", default="random,human-like")
    es.add_argument("--points", type=int, default=10_000, help="points per competitive row")
    es.add_argument("--rallies", type=int, default=1000, help="rallies per cooperative row")
    es.add_argument(
        "--run",
        action="append",
        default=[],
        metavar="NAME=DIR",
        help="a training run whose per-iteration curve to draw (repeatable)",
    )
    es.add_argument(
        "--head-to-head",
        action="append",
        default=[],
        metavar="A:B",
        help="two competitive rows to play each other (default ours:rl where both exist)",
    )
    es.add_argument("--players", default="floating", help="floating (with human limits) or humanoid (wbc)")
    es.add_argument("--jobs", type=int, default=2)
    es.add_argument("--out", default="docs/results")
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
    elif args.command == "strategy":
        from training.strategy.ibc import IbcConfig, run

        config = IbcConfig(goal=args.goal, opponent=args.opponent, players=args.players,
                           iterations=args.iterations, points=args.points, jobs=args.jobs, seed=args.seed,
                           credit=args.credit, init=args.init)  # fmt: skip
        print(json.dumps(run(config, Path(args.out))))
    elif args.command == "strategy-rl":
        from training.strategy.rl import PpoConfig
        from training.strategy.rl import run as run_rl

        if args.goal not in ("competitive", "cooperative"):
            raise SystemExit(f"error: --goal must be competitive or cooperative, got {args.goal!r}")
        config = PpoConfig(goal=args.goal, opponent=args.opponent, players=args.players, iterations=args.iterations,
                           points=args.points, jobs=args.jobs, seed=args.seed)  # fmt: skip
        print(json.dumps(run_rl(config, Path(args.out))))
    elif args.command == "strategy-from-plays":
        from training.strategy.plays import fit_from_plays

        print(json.dumps(fit_from_plays(args.recordings, args.goal, Path(args.out), args.seed)))
    elif args.command == "evaluate-person":
        from training.strategy.evaluate import parse_pairs
        from training.strategy.person import evaluate_person

        policies = parse_pairs(args.policy, "--policy")
        if not policies:
            raise SystemExit("error: give at least one --policy NAME=STRATEGY")
        report = evaluate_person(policies, args.points, args.rallies, Path(args.out), jobs=args.jobs,
                                 runs=parse_pairs(args.run, "--run"))  # fmt: skip
        print(json.dumps(report["rows"]))
    elif args.command == "evaluate-strategy":
        from training.strategy.evaluate import default_rows, evaluate, parse_pairs

        comp, coop = default_rows()
        comp = parse_pairs(args.competitive, "--competitive") or comp
        coop = parse_pairs(args.cooperative, "--cooperative") or coop
        runs = {k: Path(v) for k, v in parse_pairs(args.run, "--run").items()}
        h2h = [tuple(x.split(":", 1)) for x in args.head_to_head] or (
            [("ours", "rl")] if {"ours", "rl"} <= set(comp) else [])  # fmt: skip
        for a, b in h2h:
            if a not in comp or b not in comp:
                raise SystemExit(
                    f"error: --head-to-head {a}:{b}: both must be competitive rows ({', '.join(comp)})"
                )
        evaluate(comp, coop, args.opponents.split(","), args.points, Path(args.out), runs, args.rallies,
                 jobs=args.jobs, head_to_head=h2h, players=args.players)  # fmt: skip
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
