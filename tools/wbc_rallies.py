"""Rallies on the whole-body controller, measured as the user sees them: `simulate --mode rally` with
humanoids on `--controller wbc`, against each other and against a floating paddle. Prints a JSON summary
per pairing (valid returns per rally, landing error, voids and their reasons, real-time factor, why each
rally ended and how the strokes met their goals by the steps taken for them) and writes it to
docs/results/rallies.json; docs/results/rallies.md quotes it.

    .venv/bin/python tools/wbc_rallies.py [--points 10] [--seed 11]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim_backend.io.atomic import atomic_write  # noqa: E402
from sim_backend.match.loop import simulate  # noqa: E402
from sim_backend.players.humanoid import BodyGroup  # noqa: E402
from sim_backend.settings import WBC_CONTROLLER, MatchSettings, PlayerSpec  # noqa: E402
from sim_backend.wbc.player import WholeBodyPlayer  # noqa: E402
from sim_backend.world.humanoid import joint_gains  # noqa: E402

MIN_STANCE_STEPS = 24  # a sole on the floor this many body steps (0.1 s at 240 Hz) is a stance
SOLID = ("table_solid", "net_solid", "net_post_l", "net_post_r")  # the body world's table, net and posts
PADDLE_GEOMS = ("blade", "rubber", "handle")  # the paddle may touch the table (a stroke at the table's edge)
LOST_M = 0.15  # a receiver's paddle this far from its goal at the planned contact step: the arm was lost
OFF_M = 0.05  # a stroke whose paddle is this far off at the contact step met the ball badly


class _Players:
    """The whole-body players a run makes (their `contacts`: each stroke's paddle against its goal at the
    planned contact step)."""

    def __enter__(self) -> list[WholeBodyPlayer]:
        self.made: list[WholeBodyPlayer] = []
        self._init = WholeBodyPlayer.__init__
        made, init = self.made, self._init

        def recording_init(player, *args, **kwargs):
            init(player, *args, **kwargs)
            made.append(player)

        WholeBodyPlayer.__init__ = recording_init
        return self.made

    def __exit__(self, *exc) -> None:
        WholeBodyPlayer.__init__ = self._init


def stance_slides(planted: np.ndarray, xy: np.ndarray, min_steps: int = MIN_STANCE_STEPS) -> list[float]:
    """Per stance of one sole (`planted` (n,) bool per body step, `xy` (n, 2) its centre on the floor): the
    furthest the sole moved from where it came down while it stayed down, for stances of at least `min_steps`."""
    out, start = [], None
    for i, down in enumerate([*planted.tolist(), False]):
        if down and start is None:
            start = i
        elif not down and start is not None:
            if i - start >= min_steps:
                out.append(float(np.max(np.linalg.norm(xy[start:i] - xy[start], axis=1))))
            start = None
    return out


def contact_slip_velocity(m, d, body: int, points: np.ndarray) -> np.ndarray:
    """(2,) the mean floor-plane velocity of `body`'s material points at `points` (k, 3), world: what its floor
    contacts slide at (a sole rolling about its contact, or lifting its heel, moves its centre, not these)."""
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, vel, 0)  # (angular, linear) at xpos, world
    arms = np.asarray(points, float) - d.xpos[body]
    return (vel[3:6] + np.cross(vel[0:3], arms)).mean(axis=0)[0:2]


class _BodyWatch:
    """Every body step of the run (BodyGroup.step wrapped): body parts (not the paddle) touching the table,
    net or posts and how deep, each sole's position while it is planted (on the floor, and planted in its
    whole-body player's plan: not a foot scuffing the floor in a swing), and the motors' torques against
    their limits. `players`: the whole-body players of the run (`_Players`)."""

    def __init__(self, players: list[WholeBodyPlayer]) -> None:
        self.players = players

    def __enter__(self) -> _BodyWatch:
        self.steps = self.solid_steps = 0
        self.depth_m = 0.0
        self.parts: dict[str, int] = {}
        self.soles: dict[tuple, tuple[list, list]] = {}  # (group, player, foot) -> planted flags, positions
        # (group, player, foot) -> where its floor contacts have slid to (the slide velocity summed over steps)
        self.slips: dict[tuple, list] = {}
        self.torque: list[float] = []
        self.cost_s = 0.0  # the watching's own time (taken out of the run's wall clock)
        self._step, watch = BodyGroup.step, self

        def watched(group):
            watch._step(group)
            t0 = time.perf_counter()
            watch.observe(group)
            watch.cost_s += time.perf_counter() - t0

        self._reset = BodyGroup.reset

        def reset(group, *args, **kwargs):
            # A new point puts the bodies back at their ready stance: every stance ends here.
            for key, (down, xy) in self.soles.items():
                down.append(False)
                xy.append(xy[-1] if xy else np.zeros(2))
                slip = self.slips[key]
                slip.append(slip[-1] if slip else np.zeros(2))
            return watch._reset(group, *args, **kwargs)

        BodyGroup.step, BodyGroup.reset = watched, reset
        return self

    def __exit__(self, *exc) -> None:
        BodyGroup.step, BodyGroup.reset = self._step, self._reset

    def observe(self, group) -> None:
        m, d = group.model, group.data
        if getattr(group, "_watch", None) is None:
            name = lambda i: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, i) or ""  # noqa: E731
            group._watch = (
                {i for i in range(m.ngeom) if name(i) in SOLID},
                {i for i in range(m.ngeom) if any(k in name(i) for k in PADDLE_GEOMS)},
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor"),
                [(p.foot_geom_ids, p.actuator_ids, np.array([g.force_limit_nm for g in joint_gains(p.config)]),
                  next((pl for pl in self.players if pl.model is m and pl.p is p), None))
                 for p in group.world.players],
            )  # fmt: skip
        solid, paddle, floor, players = group._watch
        self.steps += 1
        touching, on_floor = False, {}
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if g1 == floor or g2 == floor:
                on_floor.setdefault(g2 if g1 == floor else g1, []).append(c.pos.copy())
            if (g1 in solid) != (g2 in solid):
                other = g2 if g1 in solid else g1
                if other in paddle:
                    continue
                touching = True
                self.depth_m = max(self.depth_m, -float(c.dist))
                part = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, other) or str(other)
                self.parts[part] = self.parts.get(part, 0) + 1
        self.solid_steps += touching
        for k, (feet, acts, limits, wbc) in enumerate(players):
            swinging = (
                set() if wbc is None else {st.foot for st in wbc.steps if st.t_lift_s <= wbc._t < st.t_land_s}
            )
            for j, g in enumerate(feet):
                key = (id(group), k, j)
                down, xy = self.soles.setdefault(key, ([], []))
                down.append(int(g) in on_floor and j not in swinging)
                xy.append(d.geom_xpos[g, 0:2].copy())
                slip = self.slips.setdefault(key, [])
                moved = slip[-1] if slip else np.zeros(2)
                if int(g) in on_floor:
                    body = int(m.geom_bodyid[g])
                    moved = (
                        moved + contact_slip_velocity(m, d, body, np.array(on_floor[int(g)])) * m.opt.timestep
                    )
                slip.append(moved)
            self.torque.append(float(np.max(np.abs(d.actuator_force[acts]) / limits)))

    def summary(self) -> dict:
        slides = [s for down, xy in self.soles.values() for s in stance_slides(np.array(down), np.array(xy))]
        cm = np.array(slides) * 100
        slips = [s for key, (down, _) in self.soles.items()
                 for s in stance_slides(np.array(down), np.array(self.slips[key]))]  # fmt: skip
        slip_cm = np.array(slips) * 100
        tq = np.array(self.torque)
        return {
            "body_steps": self.steps,
            "steps_with_a_body_part_on_the_table_or_net": self.solid_steps,
            "deepest_m": round(self.depth_m, 4),
            "parts_on_the_table_or_net": dict(sorted(self.parts.items())),
            "stances": len(slides),
            "sole_slide_cm": {
                "median": round(float(np.median(cm)), 2), "p90": round(float(np.percentile(cm, 90)), 2),
                "max": round(float(cm.max()), 2), "over_1cm": int(np.sum(cm > 1.0)),
            } if slides else None,
            # The floor contacts' own slide per stance (the sole centre above also moves when the sole rolls).
            "contact_slide_cm": {
                "median": round(float(np.median(slip_cm)), 2), "p90": round(float(np.percentile(slip_cm, 90)), 2),
                "max": round(float(slip_cm.max()), 2), "over_1cm": int(np.sum(slip_cm > 1.0)),
            } if slips else None,
            "torque_of_limit": {
                "median": round(float(np.median(tq)), 3), "p99": round(float(np.percentile(tq, 99)), 3),
                "steps_at_limit": int(np.sum(tq >= 0.999)),
            } if len(tq) else None,
        }  # fmt: skip


def rally_ends(events: list[dict], strokes: list[dict]) -> dict[str, int]:
    """Why each rally ended, from its last hit: the receiver's stroke for that ball (`strokes`: the players'
    contact records with the playing player's index as "player") more than LOST_M from its goal at its
    planned contact step ("receiver's arm lost") or less ("receiver near its goal"), no receiver's stroke
    reached its contact step and the hitter's own stroke played the clip's face because no aimed face landed
    ("no face lands"), or met the ball more than OFF_M off its goal ("hitter's paddle off") or within it
    ("hitter on its goal": the aim, the model or the rules), or was a floating paddle ("hitter not on the
    whole-body controller"), or struck the ball 50 ms or more from its planned contact; a void by its
    reason's first word."""
    ends: dict[str, int] = {}
    start = 0
    for i, e in enumerate(events):
        if e["kind"] not in ("point", "void"):
            continue
        point = events[start : i + 1]
        start = i + 1
        hits = [h for h in point if h["kind"] == "hit"]
        if e["kind"] == "void":
            why = "void: " + str(e.get("reason", "")).split(":")[0]
        elif not hits:
            why = "no hit"
        else:
            last = hits[-1]
            mine = [
                s
                for s in strokes
                if s["player"] == 1 - last["player"] and last["t"] < s["t_s"] <= e["t"] + 0.02
            ]
            own = [s for s in strokes if s["player"] == last["player"] and abs(s["t_s"] - last["t"]) < 0.05]
            if mine:
                why = "receiver's arm lost" if mine[0]["pos_error_m"] > LOST_M else "receiver near its goal"
            elif own and not math.isfinite(own[0]["aim_miss_m"]):
                why = "no face lands"
            elif own:
                why = "hitter's paddle off" if own[0]["pos_error_m"] > OFF_M else "hitter on its goal"
            elif all(s["player"] != last["player"] for s in strokes):
                why = "hitter not on the whole-body controller"
            else:
                why = "hit 50 ms or more from its planned contact"
        ends[why] = ends.get(why, 0) + 1
    return dict(sorted(ends.items()))


def strokes_by_steps(events: list[dict], strokes: list[dict]) -> dict[str, str]:
    """Of the strokes that struck the ball or whose ball ended the rally, how many were more than OFF_M off
    their goal at the contact step, by the steps planned for them ("off / all")."""
    ends = [e["t"] for e in events if e["kind"] in ("point", "void")]
    hits = [e["t"] for e in events if e["kind"] == "hit"]
    out: dict[int, list[int]] = {}
    for s in strokes:
        if not any(abs(h - s["t_s"]) < 0.05 for h in hits) and not any(0 <= t - s["t_s"] < 0.2 for t in ends):
            continue  # played after its point was over
        n = out.setdefault(int(s["steps"]), [0, 0])
        n[0] += s["pos_error_m"] > OFF_M
        n[1] += 1
    return {f"{k} steps": f"{v[0]} / {v[1]}" for k, v in sorted(out.items())}


def measure(players: tuple[PlayerSpec, PlayerSpec], points: int, seed: int, out: Path | None) -> dict:
    with _Players() as made, _BodyWatch(made) as watch:
        start = time.perf_counter()
        rec = simulate(MatchSettings(mode="rally", points=points, seed=seed, players=players))
        wall = time.perf_counter() - start - watch.cost_s
    strokes = [dict(c, player=p.side) for p in made for c in p.contacts]
    if out is not None:
        from sim_backend.io.recording import save_recording

        save_recording(rec, out)
    rallies, hits, errors = [], 0, []
    voids = []
    for e in rec.events:
        if e["kind"] == "serve":
            hits = 0
        elif e["kind"] == "hit":
            hits += 1
        elif e["kind"] == "point":
            rallies.append(max(hits - 1, 0))  # returns: hits after the serve
        elif e["kind"] == "void":
            voids.append(e.get("reason", ""))
    for e in rec.events:
        if e["kind"] == "hit" and e.get("target") is not None:
            land = next((b for b in rec.events if b["kind"] == "bounce" and b["t"] > e["t"]), None)
            if land is not None and land["side"] == 1 - e["player"]:  # landed on the opponent's half
                errors.append(math.hypot(land["pos"][0] - e["target"][0], land["pos"][1] - e["target"][1]))
    return {
        "players": [f"{p.kind}{'/' + p.controller if p.kind == 'humanoid' else ''}" for p in players],
        "points": len(rallies),
        "returns_per_rally": round(float(np.mean(rallies)), 2) if rallies else None,
        "returns": rallies,
        "landing_error_m_median": round(float(np.median(errors)), 3) if errors else None,
        "voids": voids,
        "rally_ends": rally_ends(rec.events, strokes),
        "strokes_off_by_steps": strokes_by_steps(rec.events, strokes),
        "bodies": watch.summary(),
        "simulated_s": round(rec.duration_s, 1),
        "wall_s": round(wall, 1),
        "real_time_factor": round(rec.duration_s / wall, 2),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--out", default=str(ROOT / "docs" / "results" / "rallies.json"))
    args = ap.parse_args()
    wbc = PlayerSpec(kind="humanoid", controller=WBC_CONTROLLER)
    result = {
        "command": f"python tools/wbc_rallies.py --points {args.points} --seed {args.seed}",
        "humanoid_vs_humanoid": measure((wbc, wbc), args.points, args.seed, Path("/tmp/wbc_hh.npz")),
        "humanoid_vs_floating": measure((wbc, PlayerSpec()), args.points, args.seed, Path("/tmp/wbc_hf.npz")),
    }
    text = json.dumps(result, indent=1)
    print(text)
    with atomic_write(Path(args.out)) as tmp:
        tmp.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
