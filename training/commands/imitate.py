"""`python -m training imitate`: the latent-conditioned imitation (tracking) policy on reference clips,
exported as a tracking bundle."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

from training.commands.common import apply_overrides
from training.export import export_actor
from training.provenance import git_commit, launch_command, repo_relative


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
    from sim_backend.skill.bundle import Segment, Spec
    from sim_backend.skill.motion_clip import load_clip
    from training.imitation.env import ACTION_SPEC
    from training.imitation.env import OBS_SPEC as IMITATION_OBS
    from training.imitation.learner import ImitationLearner, ImitationLearnerConfig

    pattern = "*.npz" if skill == "universal" else f"{skill}_*.npz"
    paths = sorted(p for p in motions.glob(pattern) if skill != "universal" or not p.name.startswith("ready"))
    if not paths:
        raise SystemExit(f"error: no clips matching {pattern!r} in {motions}")
    clips = [load_clip(p) for p in paths]
    config = apply_overrides(
        list(overrides), ImitationLearnerConfig(n_envs=n_envs, total_samples=samples, seed=seed)
    )
    learner = ImitationLearner(clips, config, out)
    launch = {"command": launch_command(), "commit": git_commit(), "from_samples": learner.samples}
    if init is not None:
        if learner.samples:
            print(f"{out}: resuming from its checkpoint; --init {init} ignored", file=sys.stderr)
        else:
            learner.init_from_bundle(init)
            launch["init"] = {
                "bundle": repo_relative(init),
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
            "command": launch_command(),
            # Every training launch on this run directory (a run resumed from checkpoints has several).
            "launches": [json.loads(line) for line in launches.read_text().splitlines()]
            if launches.exists()
            else [],
            "config": json.loads(json.dumps(config, default=lambda o: getattr(o, "__dict__", str(o)))),
            "commit": git_commit(),
            "samples": learner.samples,
            "wall_clock_s": learner.wall_s,
            "clips": [p.name for p in paths],
        },
    }
    export_actor(
        out / f"imitation_{skill}.npz", learner.policy, with_latent(learner), obs_spec, ACTION_SPEC, manifest
    )
    last = history[-1] if history else {}
    return {
        k: last.get(k) for k in ("samples", "wall_s", "tracking_reward", "style_reward", "encoder_reward")
    }


def with_latent(learner):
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
