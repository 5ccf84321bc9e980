"""The mixer, learned: per ball, how the commanded skill's stroke and the universal one blend, joint by joint.

The paper's mixer omega^m(z^u, phi | s, b, delta, y) blends the universal policy's action with the
commanded skill policy's by a per-joint weight phi (Eq. 8), all other policies frozen. Here both
actions come from the one frozen tracker, following two references: the commanded skill's stroke and
the universal stroke (the best for the ball of any skill, which the analytic ball control picks: our
z^u). The mixer sees the commanded stroke's ball context and what the universal choice would do
(sim_backend.skill.mixer.MIXER_CONTEXT) and picks, once per ball, a level and a slope per joint group
(legs, torso, shoulder, elbow, wrist) of phi's sigmoid in time around the contact
(sim_backend.skill.mixer.blend_weights). One decision per ball: PPO as a contextual bandit, as for the
ball-control residual (training.ball_control).

Reward, the paper's r = 0.8 r_paddle + 0.8 r_ball + 0.2 r_style: the paddle and ball terms as in
training.ball_control.config, and for r_style the probability that the stroke is the commanded skill's
under a style discriminator of that skill fitted on the reference clips (training.mixer.config). These
discriminators (training.motions.discriminators) are a separate fit (L2 1.0) from the evaluation's test
discriminators (L2 0.3, training.evaluation.metrics), which never enter training. Without the style
term the mixer would simply play the universal stroke: it hits more balls (docs/results/skills.md, the
universal baseline) but not the commanded skill.
"""

from __future__ import annotations

from sim_backend.skill.ball_control import BALL_CONTEXT
from sim_backend.skill.bundle import BundleError, load_bundle
from sim_backend.skill.controller import SkillController
from sim_backend.skill.mixer import MIXER_ACTION, MIXER_CONTEXT
from training.ball_control.learner import BallControlLearner
from training.drill import StrokeRecord
from training.mixer.config import MixerConfig, mixer_reward, style_discriminators


class MixerLearner(BallControlLearner):
    context_spec = MIXER_CONTEXT
    action_spec = MIXER_ACTION

    def __init__(self, tracker, config: MixerConfig, run_dir, **kw) -> None:
        super().__init__(tracker, config, run_dir, **kw)
        self.style = style_discriminators(config.style_l2)
        self.ball_policy = None
        if config.ball_control:
            self.ball_policy = load_bundle(config.ball_control)
            if self.ball_policy.kind != "ball_control":
                raise BundleError(
                    f"{config.ball_control}: a {self.ball_policy.kind!r} bundle, not a ball control"
                )
            self.ball_policy.check_observation(BALL_CONTEXT, who="the ball control")

    def make_controller(self, group, physics) -> SkillController:
        controller = SkillController(
            self.tracker, self.library, physics, 0, group.world.players[0], 0.0, mixer=_Placeholder()
        )
        controller.ball_policy = self.ball_policy
        return controller

    def attach(self, controller: SkillController, sampler) -> None:
        controller.mixer = sampler

    def reward(self, rec: StrokeRecord) -> float:
        return mixer_reward(rec, self.config, self.style)


class _Placeholder:
    """Stands for the mixer until the sampler is attached (the controller needs one to track twice)."""

    def act(self, ctx):  # pragma: no cover - replaced before any ball
        raise RuntimeError("the mixer sampler was not attached")
