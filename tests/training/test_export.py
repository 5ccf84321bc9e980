"""Bundles: sim_backend's numpy runtime gives the torch actor's actions; bad bundles are refused by name."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest
import torch

from sim_backend.skill.bundle import BundleError, Segment, Spec, load_bundle
from training.export import export_actor
from training.rl.modules import ActorCritic
from training.rl.normalizer import RunningNormalizer

OBS = Spec((Segment("body", 7), Segment("ball", 9)))
ACT = Spec((Segment("pd_targets", 5),))
MANIFEST = {
    "name": "unit",
    "kind": "imitation",
    "skill": "forehand_drive",
    "control_hz": 30.0,
    "provenance": {},
}


def _trained(seed: int = 0) -> tuple[ActorCritic, RunningNormalizer]:
    torch.manual_seed(seed)
    policy = ActorCritic(OBS.size, ACT.size, (32, 16), "elu", 0.1)
    for p in policy.actor.parameters():  # undo the small last-layer init so outputs are not ~0
        torch.nn.init.normal_(p, std=0.5)
    norm = RunningNormalizer(OBS.size, clip=3.0)
    norm.update(torch.randn(500, OBS.size, dtype=torch.float64) * 2 + 1)
    return policy, norm


def _torch_actions(policy: ActorCritic, norm: RunningNormalizer, obs: np.ndarray) -> np.ndarray:
    x = torch.as_tensor(obs, dtype=torch.float64)
    policy = policy.double()
    with torch.no_grad():
        return policy.actor(norm(x)).numpy()


@pytest.mark.parametrize("dtype", [np.float32, np.float16])
def test_numpy_runtime_equals_torch(tmp_path, dtype):
    policy, norm = _trained()
    path = export_actor(tmp_path / "b.npz", policy, norm, OBS, ACT, MANIFEST, dtype=dtype)
    bundle = load_bundle(path, skill="forehand_drive")
    obs = np.random.default_rng(1).normal(1.0, 3.0, size=(64, OBS.size))
    if dtype == np.float16:
        # The stored weights are rounded to float16: torch runs the same rounded numbers.
        with torch.no_grad():
            for layer, w, b in zip(
                [m for m in policy.actor if isinstance(m, torch.nn.Linear)],
                bundle.weights,
                bundle.biases,
                strict=True,
            ):
                layer.weight.copy_(torch.as_tensor(w))
                layer.bias.copy_(torch.as_tensor(b))
    norm.mean.copy_(torch.as_tensor(bundle.obs_mean))
    norm.var.copy_(torch.as_tensor(bundle.obs_std**2 - norm.epsilon))
    expected = _torch_actions(policy, norm, obs)
    assert np.max(np.abs(bundle.act(obs) - expected)) < 1e-5
    assert bundle.act(obs).shape == (64, ACT.size)


def test_bundle_refuses_what_does_not_fit(tmp_path):
    policy, norm = _trained()
    path = export_actor(tmp_path / "b.npz", policy, norm, OBS, ACT, MANIFEST)
    with pytest.raises(BundleError, match="no such bundle"):
        load_bundle(tmp_path / "missing.npz")
    with pytest.raises(BundleError, match="not 'backhand_push'"):
        load_bundle(path, skill="backhand_push")
    other = Spec((Segment("body", 7), Segment("ball", 6)))
    with pytest.raises(BundleError, match="expects observations"):
        load_bundle(path).check_observation(other, "player 0")
    with pytest.raises(BundleError, match=r"expected \(n, 16\)"):
        load_bundle(path).act(np.zeros((2, 15)))
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(path.read_bytes()[:200])
    with pytest.raises(BundleError, match="not a readable bundle"):
        load_bundle(truncated)


def _rewrite(path, out, **changes):
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    manifest = json.loads(str(arrays["manifest"][()]))
    for k, v in changes.items():
        if k == "manifest":
            manifest.update(v)
        else:
            arrays[k] = v
    arrays["manifest"] = np.array(json.dumps(manifest))
    np.savez(out, **arrays)
    return out


def test_bundle_checks_name_the_field(tmp_path):
    policy, norm = _trained()
    path = export_actor(tmp_path / "b.npz", policy, norm, OBS, ACT, MANIFEST)
    cases = [
        ({"manifest": {"format_version": 99}}, "format version 99"),
        ({"manifest": {"kind": "dance"}}, "manifest.kind"),
        ({"manifest": {"control_hz": -1}}, "manifest.control_hz"),
        ({"obs_std": np.zeros(OBS.size, np.float32)}, "obs_std"),
        ({"w0": np.full((32, OBS.size), np.nan, np.float16)}, "non-finite"),
        ({"b1": np.zeros(3, np.float16)}, "b1"),
    ]
    for i, (change, message) in enumerate(cases):
        bad = _rewrite(path, tmp_path / f"bad{i}.npz", **change)
        with pytest.raises(BundleError, match=message):
            load_bundle(bad)
    assert zipfile.is_zipfile(path)
