"""The strategy's training: labels from a point's events worked by hand, the CVAE learning a conditional
choice and its numpy export equal to torch, and iterative behaviour cloning resuming where it stopped."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from sim_backend.skill.catalog import SKILLS
from sim_backend.strategy.base import MatchContext, ShotListQueue
from sim_backend.strategy.cvae import CvaePlay, Decoder, decode_target, encode_action
from sim_backend.strategy.observation import OBS_DIM
from training.strategy.collect import Decision, label
from training.strategy.cvae import CvaeConfig, export, fit
from training.strategy.ibc import IbcConfig, run


def _hit(t, player):
    return {"t": t, "kind": "hit", "player": player}


def _bounce(t, side):
    return {"t": t, "kind": "bounce", "side": side, "pos": [0.8 if side else -0.8, 0.1, 0.78]}


def _decision(point, t):
    return Decision(point, t, np.full(OBS_DIM, float(t)), "forehand_drive", (1.0, 0.2), struck=True)


def test_labels_from_a_points_events() -> None:
    """Learner on side 0. Point 0: 0 serves, 1 returns, 0 returns, 1 returns, 0 hits out: 1 wins.
    Point 1: 1 serves, 0 returns, 1 misses: 0 wins."""
    events = [
        {"t": 0, "kind": "serve", "player": 0}, _hit(0.1, 0), _bounce(0.2, 0), _bounce(0.5, 1),
        _hit(0.7, 1), _bounce(1.0, 0), _hit(1.2, 0), _bounce(1.5, 1), _hit(1.7, 1), _bounce(2.0, 0),
        _hit(2.2, 0), {"t": 2.6, "kind": "floor", "pos": [3, 0, 0]},
        {"t": 2.6, "kind": "point", "winner": 1, "reason": "out"},
        {"t": 3, "kind": "serve", "player": 1}, _hit(3.1, 1), _bounce(3.2, 1), _bounce(3.5, 0),
        _hit(3.7, 0), _bounce(4.0, 1), {"t": 4.6, "kind": "floor", "pos": [3, 0, 0]},
        {"t": 4.6, "kind": "point", "winner": 0, "reason": "missed"},
    ]  # fmt: skip
    decisions = [_decision(0, 0.7), _decision(0, 1.7), _decision(1, 3.1)]
    comp = label(events, decisions, side=0, cooperative=False)
    # Point 0 lost: its two shots are not kept; point 1 won: its one shot is.
    assert comp.good.tolist() == [False, False, True]
    assert comp.from_end.tolist() == [1, 0, 0]  # the learner's shots after each in its point
    assert [p["won"] for p in comp.points] == [False, True]
    # Legal returns after the serve: point 0: 1, 0 (then the out ball is not one): 3; point 1: 1.
    assert [p["returns"] for p in comp.points] == [3, 1]
    # The opponent's (player 1's) among them: point 0 its one at 0.7 and the one at 1.7; point 1 none.
    assert [p["opponent_returns"] for p in comp.points] == [2, 0]
    coop = label(events, decisions, side=0, cooperative=True)
    # Cooperative: a shot the opponent returned (point 0's first) is kept; the out ball and the miss not.
    assert coop.good.tolist() == [True, False, False]
    assert coop.landed[0] is not None and coop.landed[1] is None


def test_the_cvae_learns_a_choice_that_depends_on_the_situation_and_exports_it_exactly(tmp_path) -> None:
    """Demonstrations: drive when the ball comes from the left (obs[28] > 0), push otherwise, aimed at the
    opposite side (y = -obs[28] / 2). The decoder, sampled with u ~ N(0, I), must follow the rule."""
    rng = np.random.default_rng(0)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a small network: one thread is fastest, and never oversubscribes the machine
    obs = rng.normal(0, 1, (4000, OBS_DIM))
    left = obs[:, 28] > 0
    acts = np.array([encode_action("forehand_drive" if a else "backhand_push", (1.0, float(np.clip(-o / 2, -0.7, 0.7))))
                     for a, o in zip(left, obs[:, 28], strict=True)])  # fmt: skip
    try:
        model, _ = fit(obs, acts, CvaeConfig(steps=600))
    finally:
        torch.set_num_threads(threads)
    path = tmp_path / "s.npz"
    export(model, path, {"test": True})
    dec = Decoder(path)
    o = rng.normal(0, 1, (200, OBS_DIM))
    u = rng.normal(0, 1, (200, dec.latent_dim))
    with torch.no_grad():
        want = model.decode(
            torch.as_tensor(o, dtype=torch.float32), torch.as_tensor(u, dtype=torch.float32)
        ).numpy()
    got = np.stack([dec(o[i], u[i : i + 1])[0] for i in range(200)])
    np.testing.assert_allclose(got, want, atol=1e-5)
    play = CvaePlay(0, MatchContext(ShotListQueue(()), rng), path)
    right = 0
    errs = []
    for i in range(200):
        skill, target = play.choose(o[i])
        right += skill == ("forehand_drive" if o[i, 28] > 0 else "backhand_push")
        errs.append(abs(target[1] - np.clip(-o[i, 28] / 2, -0.7, 0.7)))
    assert right >= 190
    assert np.median(errs) < 0.05
    assert decode_target(encode_action(SKILLS[0], (5.0, -3.0))) == pytest.approx(
        (1.35, -0.7425)
    )  # on the far half


def test_iterative_behaviour_cloning_keeps_each_iteration_and_resumes(tmp_path) -> None:
    config = IbcConfig(iterations=1, points=6, jobs=1, points_per_game=6, cvae_steps=100)
    out = run(config, tmp_path)
    assert [r["iteration"] for r in out["iterations"]] == [0, 1]
    for it in (0, 1):
        folder = tmp_path / f"iter_{it:02d}"
        for name in ("data.npz", "strategy.npz", "summary.json", "skills.png", "landing.png"):
            assert (folder / name).exists(), name
    stamp = (tmp_path / "iter_01" / "strategy.npz").stat().st_mtime_ns
    again = run(config, tmp_path)  # nothing left to do: nothing is played again
    assert (tmp_path / "iter_01" / "strategy.npz").stat().st_mtime_ns == stamp
    assert len(again["iterations"]) == 2
    assert json.loads((tmp_path / "state.json").read_text())["done"] == 1
    with pytest.raises(SystemExit, match="other settings"):
        run(IbcConfig(iterations=2, points=6, jobs=1, points_per_game=6, cvae_steps=100), tmp_path)


def test_fine_tuning_a_bundle_against_the_person_stand_in(tmp_path) -> None:
    """Iteration 0 is played by the bundle (not random actions) against the scripted person, whose spec is a
    floating paddle with a club player's limits and the human-like strategy whoever the agent is."""
    from training.strategy.collect import STAND_IN, _spec
    from training.strategy.person import evaluate_person

    assert _spec("humanoid", STAND_IN) == _spec("floating", "human-like")
    assert _spec("floating", "human-like").limits == "human"
    first = tmp_path / "first"
    run(IbcConfig(iterations=1, points=6, jobs=1, points_per_game=6, cvae_steps=100), first)
    bundle = str(first / "iter_01" / "strategy.npz")
    config = IbcConfig(iterations=0, points=6, jobs=1, points_per_game=6, cvae_steps=100, init=bundle,
                       opponent=STAND_IN, goal="cooperative")  # fmt: skip
    out = run(config, tmp_path / "tuned")
    (row,) = out["iterations"]
    assert row["learner"] == bundle and row["opponent_returns"] >= 0.0
    assert (tmp_path / "tuned" / "iter_00" / "strategy.npz").exists()
    with pytest.raises(SystemExit, match="not a strategy bundle"):
        IbcConfig(iterations=0, init=str(tmp_path / "missing.npz")).check()
    with pytest.raises(SystemExit, match="--iterations must be positive"):
        IbcConfig(iterations=0).check()
    report = evaluate_person({"initial": bundle}, 4, 2, tmp_path / "results", jobs=1, runs={"x": "cmd"})
    (r,) = report["rows"]
    assert r["points"] >= 4 and r["rallies"] >= 2 and 0.0 <= r["win_rate"] <= 1.0
    text = (tmp_path / "results" / "person.md").read_text()
    assert "| initial |" in text and "0.64, 4.04" in text and "`cmd`" in text


def test_the_rl_baselines_bundle_plays_its_torch_policy(tmp_path) -> None:
    """The exported PPO policy: its numpy network equals torch's; its skills follow the softmax and its
    targets the Gaussian (mean and standard deviation by the sample, 4000 draws)."""
    from training.strategy.rl import Policy, PpoConfig, export_policy

    torch.manual_seed(3)
    model = Policy(PpoConfig(init_log_std=np.log(0.1)))
    path = tmp_path / "rl.npz"
    export_policy(model, path, {})
    rng = np.random.default_rng(5)
    obs = rng.normal(0, 1, OBS_DIM)
    dec = Decoder(path)
    with torch.no_grad():
        ds, dt, _ = model.dist(torch.as_tensor(obs[None], dtype=torch.float32))
    np.testing.assert_allclose(dec(obs, np.zeros((1, 0)))[0, -2:], dt.mean[0].numpy(), atol=1e-5)
    play = CvaePlay(0, MatchContext(ShotListQueue(()), rng), path)
    draws = [play.sample_policy(obs)[2] for _ in range(4000)]
    share = np.bincount([d["skill_index"] for d in draws], minlength=len(SKILLS)) / 4000
    np.testing.assert_allclose(share, ds.probs[0].numpy(), atol=0.03)
    raw = np.array([d["raw_target"] for d in draws])
    np.testing.assert_allclose(raw.mean(0), dt.mean[0].numpy(), atol=0.01)
    np.testing.assert_allclose(raw.std(0), [0.1, 0.1], rtol=0.05)


def test_evaluate_strategy_writes_its_tables_and_figures(tmp_path) -> None:
    from training.strategy.evaluate import entropy_bits, evaluate, zone_counts

    assert (
        entropy_bits(np.array([1, 1, 1, 1])) == pytest.approx(2.0) and entropy_bits(np.array([5, 0])) == 0.0
    )
    # Thirds of the far half: a landing 0.2 m past the net on the hitter's left (+y) is zone (0, 2).
    assert zone_counts(np.array([[0.2, 0.5], [1.2, -0.5], [np.nan, np.nan]])).tolist() == [
        0,
        0,
        1,
        0,
        0,
        0,
        1,
        0,
        0,
    ]
    report = evaluate({"random": "random"}, {}, ["random"], 4, tmp_path, jobs=1)
    (row,) = report["table3"]
    assert row["decided"] >= 4 and 0.0 <= row["win_rate"] <= 1.0
    text = (tmp_path / "strategy.md").read_text()
    assert "| competitive | random | random |" in text
    assert json.loads((tmp_path / "strategy.json").read_text())["table3"][0]["strategy"] == "random"
    assert (tmp_path / "strategy" / "landing_competitive_random_vs_random.png").exists()


def test_a_strategy_is_fitted_from_a_recordings_kept_decisions(tmp_path) -> None:
    """A match keeps each choosing player's decisions (always when a person plays): one struck decision per
    stroke after the serve, as the events count them; strategy-from-plays fits and exports a bundle on them."""
    from sim_backend.io.live import start_pose
    from sim_backend.io.poses import write_poses_csv
    from sim_backend.io.recording import save_recording
    from sim_backend.match.loop import simulate
    from sim_backend.settings import MatchSettings, PlayerSpec
    from sim_backend.strategy.cvae import Decoder
    from sim_backend.strategy.decisions import from_meta
    from training.strategy.plays import fit_from_plays

    human = PlayerSpec(limits="human")
    rec = simulate(
        MatchSettings(mode="match", points=6, seed=4, players=(human, human)), record_decisions=True
    )
    assert set(rec.meta["decisions"]) == {"0", "1"}
    for side in (0, 1):
        struck = [d for d in from_meta(rec.meta["decisions"][str(side)]) if d.struck]
        serves, strokes, after_serve = 0, 0, False
        for e in rec.events:
            if e["kind"] == "serve":
                after_serve = True
            elif e["kind"] == "hit":
                if after_serve and e["player"] == side:
                    serves += 1
                elif e["player"] == side:
                    strokes += 1
                after_serve = False
        assert len(struck) == strokes, (side, len(struck), strokes, serves)
    path = tmp_path / "play.npz"
    save_recording(rec, path)
    summary = fit_from_plays([str(path)], "cooperative", tmp_path / "out", steps=50)
    assert summary["demonstrations"] >= 2 and Decoder(tmp_path / "out" / "strategy.npz").latent_dim == 4
    # Against a person (holding still: it never strikes), the agent's decisions are kept unasked.
    pos, quat = start_pose(1)
    poses = write_poses_csv(tmp_path / "still.csv", [0.0], [pos], [quat])
    person = PlayerSpec(kind="person", poses=str(poses))
    rec = simulate(MatchSettings(mode="match", points=2, seed=1, players=(human, person)))
    assert set(rec.meta["decisions"]) == {"0"}
    save_recording(rec, tmp_path / "person.npz")
    with pytest.raises(SystemExit, match="demonstrations"):
        fit_from_plays([str(tmp_path / "person.npz")], "competitive", tmp_path / "none")
    with pytest.raises(SystemExit, match="keeps no decisions"):
        fit_from_plays([str(_plain(tmp_path))], "competitive", tmp_path / "x")


def _plain(tmp_path):
    from sim_backend.io.recording import save_recording
    from sim_backend.match.loop import simulate
    from sim_backend.settings import MatchSettings

    path = tmp_path / "plain.npz"
    save_recording(simulate(MatchSettings(mode="match", points=1, seed=2)), path)
    return path
