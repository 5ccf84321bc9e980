"""Are the skills separable? A nearest-centroid classifier on the paddle's state at contact."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sim_backend.skill.motion_clip import MotionClip, paddle_normal


def contact_features(clip: MotionClip) -> np.ndarray:
    """(9,) in the pelvis' heading frame: paddle position from the pelvis, face normal, paddle velocity."""
    f = clip.contact_frame
    w, x, y, z = clip.qpos[f, 3:7]
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    c, s = np.cos(-yaw), np.sin(-yaw)
    heading = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    rel = clip.paddle_pos[f] - clip.qpos[f, :3]
    return np.concatenate(
        [heading @ rel, heading @ paddle_normal(clip.paddle_quat[f]), heading @ clip.paddle_vel[f]]
    )


@dataclass(frozen=True)
class NearestCentroid:
    """Standardised features, one centroid per skill."""

    labels: tuple[str, ...]
    centroids: np.ndarray
    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, features: np.ndarray, labels: Sequence[str]) -> NearestCentroid:
        mean, std = features.mean(axis=0), features.std(axis=0) + 1e-9
        z = (features - mean) / std
        names = tuple(sorted(set(labels)))
        lab = np.asarray(labels)
        return cls(names, np.stack([z[lab == n].mean(axis=0) for n in names]), mean, std)

    def predict(self, features: np.ndarray) -> list[str]:
        z = (np.atleast_2d(features) - self.mean) / self.std
        d = np.linalg.norm(z[:, None, :] - self.centroids[None], axis=2)
        return [self.labels[i] for i in d.argmin(axis=1)]


def held_out_accuracy(train: Sequence[MotionClip], test: Sequence[MotionClip]) -> float:
    """Fraction of `test` clips whose skill the classifier fitted on `train` names correctly."""
    model = NearestCentroid.fit(np.stack([contact_features(c) for c in train]), [c.skill for c in train])
    predicted = model.predict(np.stack([contact_features(c) for c in test]))
    return float(np.mean([p == c.skill for p, c in zip(predicted, test, strict=True)]))
