"""Ball control, learned: a residual on top of the analytic stroke choice, trained by PPO in the drill.

For each ball the analytic ball control (sim_backend.skill.ball_control.BallControl) picks the stroke,
its variation, timing, floor shift and aim from the flight prediction. It cannot know how the
tracking policy will actually execute the stroke (late, short, drifting). The learned part
omega(a | context) sees what the analytic choice saw and chose (sim_backend.skill.ball_control.BALL_CONTEXT:
the ball at contact, the target, the skill command, the chosen contact point, aim, lead and move) and
outputs a correction (BALL_ACTION: contact offset, yaw, timing). One decision per ball, so PPO runs
as a contextual bandit: every ball is a one-step episode. The reward: training.ball_control.config.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from sim_backend.ballistics.launcher import LaunchSpec
from sim_backend.skill.ball_control import BALL_ACTION, BALL_CONTEXT
from sim_backend.skill.controller import SkillController
from sim_backend.skill.reference import StrokeLibrary
from sim_backend.world.humanoid import PlayerConfig
from training.ball_control.config import BallControlConfig, ball_reward
from training.drill import StrokeRecord, run_drill
from training.rl.checkpoint import load_checkpoint, save_checkpoint
from training.rl.modules import ActorCritic
from training.rl.normalizer import RunningNormalizer
from training.rl.runner import pick_device


class _Sampler:
    """The exploring ball policy inside the drill: records each decision for the update."""

    def __init__(self, learner: BallControlLearner) -> None:
        self.learner = learner
        self.ball = 0
        self.samples: dict[int, tuple] = {}

    def act(self, ctx: np.ndarray) -> np.ndarray:
        ln = self.learner
        x = torch.as_tensor(ctx, dtype=torch.float32, device=ln.device)
        with torch.no_grad():
            xn = ln.normalizer(x)
            dist = ln.policy.distribution(xn)
            action = dist.sample()
            self.samples[self.ball] = (
                x[0],
                action[0],
                dist.log_prob(action).sum(-1)[0],
                ln.policy.value(xn)[0],
            )
        return action.cpu().numpy()


class BallControlLearner:
    """PPO as a contextual bandit in the drill: one decision per ball (the ball-control residual).

    Subclasses change what is decided (`context_spec`, `action_spec`, `attach`) and how it is scored
    (`reward`): training.mixer.learner.MixerLearner.
    """

    context_spec = BALL_CONTEXT
    action_spec = BALL_ACTION

    def attach(self, controller: SkillController, sampler) -> None:
        controller.ball_policy = sampler

    def make_controller(self, group, physics) -> SkillController:
        return SkillController(self.tracker, self.library, physics, 0, group.world.players[0], 0.0)

    def reward(self, rec: StrokeRecord) -> float:
        return ball_reward(rec, self.config)

    def __init__(
        self,
        tracker,
        config: BallControlConfig,
        run_dir: str | Path,
        launch: LaunchSpec = LaunchSpec(),
        quiet=False,
    ):
        self.config = config
        self.tracker = tracker
        self.launch = launch
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.quiet = quiet
        self.device = pick_device(config.device)
        torch.manual_seed(config.seed)
        self.library = StrokeLibrary.load()
        self.normalizer = RunningNormalizer(self.context_spec.size).to(self.device)
        self.policy = ActorCritic(
            self.context_spec.size,
            self.action_spec.size,
            config.hidden_sizes,
            config.activation,
            config.action_std,
        ).to(self.device)
        self.optimizer = torch.optim.Adam(self.policy.parameters(), lr=config.learning_rate)
        self.generator = torch.Generator().manual_seed(config.seed)
        self.balls = self.updates = 0
        self.wall_s = 0.0
        counters = load_checkpoint(self.checkpoint_path, self._modules(), self.generator, self.device)
        if counters is not None:
            self.balls, self.updates, self.wall_s = counters["balls"], counters["updates"], counters["wall_s"]
            self._log(f"resumed at {self.balls} balls (update {self.updates})")

    @property
    def checkpoint_path(self) -> Path:
        return self.run_dir / "checkpoint.pt"

    def _modules(self) -> dict:
        return {"policy": self.policy, "normalizer": self.normalizer, "optimizer": self.optimizer}

    def save(self) -> None:
        save_checkpoint(self.checkpoint_path, self._modules(), {"balls": self.balls, "updates": self.updates, "wall_s": self.wall_s},
                        self.generator, asdict(self.config))  # fmt: skip

    def _log(self, text: str) -> None:
        if not self.quiet:
            print(text, file=sys.stderr, flush=True)

    def collect(self, n: int, seed: int):
        sampler = _Sampler(self)

        def make(group, physics):
            c = self.make_controller(group, physics)
            self.attach(c, sampler)
            return c

        def progress(b: int) -> None:
            sampler.ball = b

        result = run_drill(
            PlayerConfig(), make, n, self.launch, seed=seed, max_hits=self.config.max_hits, progress=progress
        )
        return result, sampler.samples

    def train(self) -> list[dict]:
        cfg = self.config
        history = []
        while self.balls < cfg.total_balls:
            start = time.perf_counter()
            result, samples = self.collect(cfg.balls_per_update, seed=cfg.seed * 100_003 + self.updates)
            strokes = result.strokes
            # ball i of the drill was planned when the sampler's counter read i (progress runs after plan)
            keys = sorted(k for k in samples if k < len(strokes))
            if len(keys) < 8:
                raise RuntimeError(f"only {len(keys)} of {len(strokes)} balls reached the ball policy")
            obs = torch.stack([samples[k][0] for k in keys])
            actions = torch.stack([samples[k][1] for k in keys])
            old_logp = torch.stack([samples[k][2] for k in keys])
            rewards = torch.tensor(
                [self.reward(strokes[k]) for k in keys], dtype=torch.float32, device=self.device
            )
            self.normalizer.update(obs)
            stats = self._update(obs, actions, old_logp, rewards)
            self.balls += len(strokes)
            self.updates += 1
            self.wall_s += time.perf_counter() - start
            m = {
                "update": self.updates,
                "balls": self.balls,
                "wall_s": round(self.wall_s, 1),
                "reward": float(rewards.mean()),
                "contact_rate": float(np.mean([s.hit for s in strokes])),
                "good_return_rate": float(np.mean([s.good for s in strokes])),
                "closest_m": float(np.median([0.0 if s.hit else s.closest_m for s in strokes])),
                "avg_hits": float(np.mean(result.hits_per_episode())),
                **stats,
            }
            history.append(m)
            with open(self.run_dir / "metrics.jsonl", "a") as f:
                f.write(json.dumps(m) + "\n")
            rate = self.balls / max(self.wall_s, 1e-9)
            self._log(
                f"update {self.updates}: {self.balls} balls, reward {m['reward']:.3f}, contact {m['contact_rate']:.2f}, "
                f"good {m['good_return_rate']:.2f}, closest {m['closest_m']:.3f} m, {rate:.1f} balls/s, "
                f"~{(cfg.total_balls - self.balls) / max(rate, 1e-9) / 60:.0f} min left"
            )
            if self.updates % cfg.checkpoint_every_updates == 0:
                self.save()
        self.save()
        return history

    def _update(self, obs, actions, old_logp, rewards) -> dict:
        cfg = self.config
        x = self.normalizer(obs)
        with torch.no_grad():
            adv = rewards - self.policy.value(x)
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        n = len(x)
        pl = vl = 0.0
        k = 0
        for _ in range(cfg.epochs):
            order = torch.randperm(n, generator=self.generator).to(x.device)
            for s in range(0, n, cfg.minibatch_size):
                idx = order[s : s + cfg.minibatch_size]
                dist = self.policy.distribution(x[idx])
                ratio = torch.exp(dist.log_prob(actions[idx]).sum(-1) - old_logp[idx])
                a = adv[idx]
                policy_loss = -torch.min(ratio * a, torch.clamp(ratio, 1 - cfg.clip, 1 + cfg.clip) * a).mean()
                value_loss = (self.policy.value(x[idx]) - rewards[idx]).pow(2).mean()
                loss = policy_loss + cfg.value_coef * value_loss
                self.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.policy.parameters(), 1.0)
                self.optimizer.step()
                pl += policy_loss.item()
                vl += value_loss.item()
                k += 1
        return {"policy_loss": pl / k, "value_loss": vl / k}
