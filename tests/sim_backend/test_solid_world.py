"""The body world is solid: a body that falls onto the table rests on it; a fall voids the point."""

from __future__ import annotations

import mujoco
import numpy as np

from sim_backend.match.loop import simulate
from sim_backend.players import humanoid as humanoid_player
from sim_backend.settings import MatchSettings, PlayerSpec
from sim_backend.world.body_world import build_body_world
from sim_backend.world.humanoid import PlayerConfig

TABLE_SURFACE_Z_M = 0.76  # ITTF: the playing surface 76 cm above the floor


def test_a_limp_body_dropped_over_the_table_comes_to_rest_on_its_top() -> None:
    world = build_body_world([PlayerConfig()], motors=[True])
    m, p = world.model, world.players[0]
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("ready").id)
    # Lying flat (pelvis rotated 90 degrees about y), 0.3 m above the table's centre line on the near half.
    d.qpos[p.root_qpos] = [-0.7, 0.0, TABLE_SURFACE_Z_M + 0.3, np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0]
    d.ctrl[:] = 0.0  # limp: zero torque on every motor
    for _ in range(int(1.5 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    # The body's colliding geoms and the blade (rubbers and handle are visual only).
    player_geoms = [
        g for g in range(m.ngeom) if m.body_rootid[m.geom_bodyid[g]] == p.body_ids[0] and m.geom_contype[g]
    ]
    over_table = [
        g for g in player_geoms if abs(d.geom_xpos[g, 0]) < 1.37 and abs(d.geom_xpos[g, 1]) < 0.7625
    ]
    # The pelvis and every part over the table rest on its top, none of them under it.
    assert int(p.body_ids[0]) in {int(m.geom_bodyid[g]) for g in over_table}
    lowest = min(d.geom_xpos[g, 2] for g in over_table)
    assert lowest > TABLE_SURFACE_Z_M, lowest
    assert abs(d.qpos[p.root_qpos.start + 2] - TABLE_SURFACE_Z_M) < 0.2
    assert np.linalg.norm(d.qvel[p.root_qvel][0:3]) < 0.2  # come to rest


def test_a_fall_voids_the_point_and_the_match_goes_on(monkeypatch) -> None:
    # Player 0's humanoid "falls" 1.5 s into the first point; the point is voided with the reason and
    # the next points are played from the ready stance.
    calls = {"n": 0}
    real = humanoid_player.BodyGroup.fallen

    def falls_once(self):
        calls["n"] += 1
        if self.data.time > 1.5 and calls.get("done") is None:
            calls["done"] = True
            return [0]
        return real(self)

    monkeypatch.setattr(humanoid_player.BodyGroup, "fallen", falls_once)
    players = (PlayerSpec(kind="humanoid", controller="none"), PlayerSpec())
    rec = simulate(MatchSettings(mode="match", points=2, seed=2, players=players, first_server=1))
    voids = [e for e in rec.events if e["kind"] == "void"]
    assert len(voids) == 1 and voids[0]["reason"].startswith("fall: player 0")
    assert sum(e["kind"] == "point" for e in rec.events) == 2
