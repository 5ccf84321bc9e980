"""Does a stroke move like a skill's reference clips? One logistic discriminator per skill, on the joints.

Each skill's discriminator is fitted on the reference clips alone (that skill's clips positive, all other
stroke clips negative): an L2-regularised logistic regression on the joint angles at seven instants from
0.4 s before the contact to 0.2 s after (`descriptor` of a `clip_window`; the drill records a simulated
stroke's window the same way, training.drill.StrokeRecord.window). The evaluation's discriminator score
uses them at L2 0.3 (training.evaluation.metrics), the mixer's style reward at L2 1.0 (training.mixer).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sim_backend.skill.catalog import SKILLS
from sim_backend.skill.motion_clip import MotionClip

# Seven instants, at 30 Hz steps from the drill's window (-12 .. +6 steps around the contact).
DESCRIPTOR_STEPS = (0, 3, 6, 9, 12, 15, 18)


def clip_window(clip: MotionClip) -> np.ndarray:
    """(19, 31) joint angles of a stroke clip at 30 Hz from 0.4 s before its contact to 0.2 s after."""
    times = clip.contact_frame / clip.fps + np.arange(-12, 7) / 30.0
    frames = np.clip(np.round(times * clip.fps).astype(int), 0, clip.n_frames - 1)
    return clip.qpos[frames, 7:]


def descriptor(window: np.ndarray) -> np.ndarray:
    return np.asarray(window)[list(DESCRIPTOR_STEPS)].reshape(-1)


class TestDiscriminators:
    """One logistic regression per skill on clip descriptors (see the module docstring)."""

    def __init__(
        self, clips: Sequence[MotionClip], l2: float = 0.3, steps: int = 3000, lr: float = 0.5
    ) -> None:
        strokes = [c for c in clips if c.contact_frame >= 0]
        x = np.stack([descriptor(clip_window(c)) for c in strokes])
        self.mean, self.std = x.mean(0), x.std(0) + 1e-6
        xs = (x - self.mean) / self.std
        labels = np.array([c.skill for c in strokes])
        self.weights: dict[str, tuple[np.ndarray, float]] = {}
        self.train_accuracy: dict[str, float] = {}
        for skill in SKILLS:
            y = (labels == skill).astype(float)
            # Balance the 1:4 classes so the discriminator is not a majority vote.
            wts = np.where(y > 0, 0.5 / max(y.mean(), 1e-9), 0.5 / max(1 - y.mean(), 1e-9)) / len(y)
            w, b = np.zeros(xs.shape[1]), 0.0
            for _ in range(steps):
                p = 1 / (1 + np.exp(-(xs @ w + b)))
                g = wts * (p - y)
                w -= lr * (xs.T @ g + l2 * w)
                b -= lr * g.sum()
            self.weights[skill] = (w, b)
            self.train_accuracy[skill] = float(np.mean(((xs @ w + b) > 0) == (y > 0)))

    def probability(self, skill: str, window: np.ndarray) -> float:
        w, b = self.weights[skill]
        z = (descriptor(window) - self.mean) / self.std
        return float(1 / (1 + np.exp(-(z @ w + b))))

    def score(self, skill: str, window: np.ndarray) -> float:
        return -math.log(max(1.0 - self.probability(skill, window), 1e-4))
