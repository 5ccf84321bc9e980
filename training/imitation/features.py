"""Per-frame motion features for the style discriminator, computed alike from clips and from the simulator.

One frame: root height (1), root orientation in the heading frame as two rotation columns (6), root
linear and angular velocity in the heading frame (3 + 3), hinge angles and velocities (31 + 31), and
the head, hands and feet relative to the root in the heading frame (15): 90 numbers. A transition is
two consecutive frames one control step apart (180).
"""

from __future__ import annotations

import numpy as np

from sim_backend.skill.motion_clip import MotionClip
from sim_backend.skill.observations import heading_rotation, yaw_of
from sim_backend.world.ball_world import quat_to_mat
from sim_backend.world.humanoid import BODY_NAMES

KEY_BODIES = ("head", "right_hand", "left_hand", "right_foot", "left_foot")
FRAME_SIZE = 1 + 6 + 3 + 3 + 31 + 31 + 3 * len(KEY_BODIES)


def frame_features(qpos: np.ndarray, qvel: np.ndarray, key_pos: np.ndarray) -> np.ndarray:
    """(n, FRAME_SIZE) from qpos (n, 38), qvel (n, 37: root linear world, angular local, hinges) and key bodies (n, 5, 3)."""
    root, quat = qpos[:, 0:3], qpos[:, 3:7]
    heading = heading_rotation(yaw_of(quat))
    rot = quat_to_mat(quat)
    local = np.einsum("nij,njk->nik", heading, rot)
    ang_world = np.einsum("nij,nj->ni", rot, qvel[:, 3:6])
    rel = np.einsum("nij,nkj->nki", heading, key_pos - root[:, None, :]).reshape(len(qpos), -1)
    return np.concatenate(
        [
            root[:, 2:3],
            local[:, :, 0],
            local[:, :, 1],
            np.einsum("nij,nj->ni", heading, qvel[:, 0:3]),
            np.einsum("nij,nj->ni", heading, ang_world),
            qpos[:, 7:],
            qvel[:, 6:],
            rel,
        ],
        axis=1,
    )


def clip_features(clip: MotionClip, qvel: np.ndarray) -> np.ndarray:
    """Features of every frame of a clip, given its per-frame qvel (n_frames, 37)."""
    key = clip.body_pos[:, [BODY_NAMES.index(n) for n in KEY_BODIES]]
    return frame_features(clip.qpos, qvel, key)


class ReferenceTransitions:
    """Samples (s, s') feature pairs from clips, `step_s` apart, as the discriminator's positives."""

    def __init__(
        self, clips: list[MotionClip], clip_qvel: list[np.ndarray], step_s: float, seed: int = 0
    ) -> None:
        self.features = [clip_features(c, v) for c, v in zip(clips, clip_qvel, strict=True)]
        self.offsets = [max(1, int(round(step_s * c.fps))) for c in clips]
        self.rng = np.random.default_rng(seed)

    def sample(self, n: int) -> np.ndarray:
        out = np.empty((n, 2 * FRAME_SIZE))
        which = self.rng.integers(len(self.features), size=n)
        for i, c in enumerate(which):
            f, k = self.features[c], self.offsets[c]
            t = int(self.rng.integers(len(f) - k))
            out[i, :FRAME_SIZE], out[i, FRAME_SIZE:] = f[t], f[t + k]
        return out
