"""The certificate on scenes nobody tuned for: seeded random scenes (`ikq_sim.env.scene_gen`:
walls, several boxes, boxes beside the links, late obstacles, random layouts), corrected
episodes with the robot's default corrector configuration (no overrides unless --param), n
cycling through --n. MuJoCo's clearance measures every episode; the loop never sees it.

Episodes that no controller can be blamed for are listed apart ("excluded"): the start is
already inside the buffer, or a late obstacle appears inside it, or appears so close in front of
the moving arm that the arm, braking from that very step, enters the buffer anyway (measured in
MuJoCo: a second env showing what is visible from that step is put in the arm's state and the
loop's own hold drives it for BRAKE_STEPS; the reach of a stop, as a stopping distance is in
speed-and-separation monitoring). Exit status 1 if any other episode collided or came closer
than the buffer.

    .venv/bin/python scripts/scene_sweep.py --scenes-per-kind 12 --episodes 5   # 300 episodes
    .venv/bin/python scripts/scene_sweep.py --scenes-per-kind 1 --episodes 1    # a smoke run

Writes episodes.csv and summary.json into --out (default results/scene-sweep).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import multiprocessing as mp
import sys
import time
from pathlib import Path

BRAKE_STEPS = 20  # 1 s of the hold: the arm has stopped long before
_state: dict = {}


def _init(overrides: dict) -> None:
    _state["overrides"] = overrides


class BrakingProbe:
    """MuJoCo's closest distance while the arm brakes (the loop's hold) from a given state,
    with the obstacles visible from a given step: whether a stop at that step could still keep
    the buffer. An env per appearance step, built on first use."""

    def __init__(self, scenario):
        self.scenario = scenario
        self.envs: dict = {}

    def _env(self, step: int):
        from dataclasses import replace

        from ikq_sim.env.gym_env import ReachGymEnv

        if step not in self.envs:
            shown = [
                replace(o, appear_at_step=0)
                for o in self.scenario.obstacles
                if o.appear_at_step <= step
            ]
            gym = ReachGymEnv(replace(self.scenario, obstacles=tuple(shown)))
            gym.reset(seed=0)
            self.envs[step] = gym.task
        return self.envs[step]

    def clearance_m(self, step: int, qpos, qvel) -> float:
        import mujoco

        from ikq_sim.corrected import hold_action

        task = self._env(step)
        task.reset()
        d = task.mj_data
        d.qpos[:], d.qvel[:] = qpos, qvel
        mujoco.mj_forward(task.mj_model, d)
        task.sync_arm_controller()
        q_hold = task.arm_q()
        closest = task.min_distance_m()[0]
        for _ in range(BRAKE_STEPS):
            task.step(hold_action(q_hold, task.arm_q(), task.arm_qd()))
            closest = min(closest, task.min_distance_m()[0])
        return closest


def run_scene(job: tuple[str, int, list[tuple[int, int]]]) -> list[dict]:
    """All episodes of one scene (the env is built once per scene)."""
    from ikq_sim.env.scene_gen import generate
    from ikq_sim.episode import LocalEpisodes

    kind, scene_seed, episodes = job
    scenario = generate(kind, scene_seed)
    local = LocalEpisodes(scenario, overrides=_state["overrides"], timeout_s=5.0)
    env = local.env
    appear = {o.appear_at_step for o in scenario.obstacles if o.appear_at_step > 0}
    probe = BrakingProbe(scenario)
    rows = []
    for seed, n in episodes:
        env.reset(seed)  # measure the start as the episode will have it (same seed)
        start_m = env.last_distance_m
        at_appearance = [math.inf, math.inf]  # clearance then, and while braking from then

        def trace(at_appearance=at_appearance, **_):
            if env.steps in appear:  # obstacles placed at the end of this step
                at_appearance[0] = min(at_appearance[0], env.task.min_distance_m()[0])
                d = env.task.mj_data
                braking = probe.clearance_m(env.steps, d.qpos.copy(), d.qvel.copy())
                at_appearance[1] = min(at_appearance[1], braking)

        r = local.run(seed, n_points=n, trace=trace)
        rows.append(
            {
                "kind": kind,
                "scene_seed": scene_seed,
                "seed": seed,
                "n": n,
                "collided": r.collided,
                "first_contact": r.first_contact,
                "min_distance_m": r.min_distance_m,
                "min_distance_pair": r.min_distance_pair,
                "start_clearance_m": start_m,
                "appear_clearance_m": at_appearance[0],
                "braking_clearance_m": at_appearance[1],
                "success": r.success,
                "steps": r.steps,
                "corrector_calls": r.corrector_calls,
                "off_plan_stops": r.off_plan_stops,
                "scene_change_stops": r.scene_change_stops,
                "failsafe": r.failsafe,
                "held": r.held,
                "uncorrected_steps": r.uncorrected_steps,
            }
        )
    return rows


def summarize(rows: list[dict], buffer_m: float) -> dict:
    def excluded(r):
        return (
            min(r["start_clearance_m"], r["appear_clearance_m"], r["braking_clearance_m"])
            < buffer_m
        )

    cells = {}
    for r in rows:
        cell = cells.setdefault(
            f"{r['kind']} n={r['n']}",
            {
                "episodes": 0,
                "excluded": 0,
                "collisions": 0,
                "below_buffer": 0,
                "successes": 0,
                "min_distance_m": math.inf,
                "off_plan_stops": 0,
                "corrector_calls": 0,
            },
        )
        cell["episodes"] += 1
        if excluded(r):
            cell["excluded"] += 1
            continue
        cell["collisions"] += bool(r["collided"])
        cell["below_buffer"] += r["min_distance_m"] < buffer_m
        cell["successes"] += bool(r["success"])
        cell["min_distance_m"] = min(cell["min_distance_m"], r["min_distance_m"])
        cell["off_plan_stops"] += r["off_plan_stops"]
        cell["corrector_calls"] += r["corrector_calls"]
    included = [r for r in rows if not excluded(r)]
    left_out = [r for r in rows if excluded(r)]
    return {
        "buffer_m": buffer_m,
        "episodes": len(rows),
        "excluded": len(left_out),
        "excluded_collisions": sum(bool(r["collided"]) for r in left_out),
        "excluded_by_braking": sum(
            min(r["start_clearance_m"], r["appear_clearance_m"]) >= buffer_m for r in left_out
        ),
        "collisions": sum(bool(r["collided"]) for r in included),
        "below_buffer": sum(r["min_distance_m"] < buffer_m for r in included),
        # Each one is a failure of the certificate in execution: named, to be looked at.
        "below_buffer_episodes": [
            {
                k: r[k]
                for k in (
                    "kind",
                    "scene_seed",
                    "seed",
                    "n",
                    "min_distance_m",
                    "min_distance_pair",
                    "failsafe",
                    "held",
                )
            }
            for r in included
            if r["min_distance_m"] < buffer_m
        ],
        "min_distance_m": min((r["min_distance_m"] for r in included), default=math.nan),
        "uncorrected_steps": sum(r["uncorrected_steps"] for r in rows),
        "cells": cells,
    }


def main(argv=None, repo: Path | None = None) -> int:
    """`repo`: the checkout whose results/ it writes (default: the working directory)."""
    repo = repo or Path.cwd()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scenes-per-kind", type=int, default=12)
    ap.add_argument("--episodes", type=int, default=5, help="episodes per scene")
    ap.add_argument("--first-scene", type=int, default=0, help="scene seeds start here")
    ap.add_argument("--n", default="7,9,11", help="points executed per correction, cycled")
    ap.add_argument("--kinds", default=None, help="comma-separated subset of the kinds")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="corrector parameter override (JSON value); default: none",
    )
    ap.add_argument("--out", type=Path, default=repo / "results" / "scene-sweep")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = ap.parse_args(argv)

    from ikq_sim.corrected import resolved_params
    from ikq_sim.env.scene_gen import KINDS

    overrides = {}
    for kv in args.param:
        key, _, value = kv.partition("=")
        overrides[key] = json.loads(value)
    params = resolved_params(overrides)
    kinds = args.kinds.split(",") if args.kinds else list(KINDS)
    ns = [int(v) for v in args.n.split(",")]
    jobs = []
    for kind in kinds:
        for s in range(args.first_scene, args.first_scene + args.scenes_per_kind):
            eps = [
                (1000 * s + e, ns[(s * args.episodes + e) % len(ns)]) for e in range(args.episodes)
            ]
            jobs.append((kind, s, eps))
    total = sum(len(j[2]) for j in jobs)
    print(
        f"scene sweep: {len(jobs)} scenes, {total} episodes, n in {ns}, "
        f"overrides {overrides or 'none'}",
        flush=True,
    )
    t0 = time.perf_counter()
    rows: list[dict] = []
    ctx = mp.get_context("spawn")
    with ctx.Pool(args.workers, initializer=_init, initargs=(overrides,)) as pool:
        for scene_rows in pool.imap_unordered(run_scene, jobs):
            rows.extend(scene_rows)
            bad = [r for r in scene_rows if r["min_distance_m"] < params["buffer_m"]]
            print(
                f"  {len(rows)}/{total} episodes ({time.perf_counter() - t0:.0f} s)"
                + (
                    f"; {scene_rows[0]['kind']}-{scene_rows[0]['scene_seed']}: "
                    f"{len(bad)} below the buffer"
                    if bad
                    else ""
                ),
                flush=True,
            )
    rows.sort(key=lambda r: (r["kind"], r["scene_seed"], r["seed"]))
    summary = summarize(rows, float(params["buffer_m"]))
    summary["params"] = params
    summary["args"] = " ".join(  # how it was run, less where it wrote to
        a
        for a, prev in zip(argv, ["", *argv], strict=False)
        if not (a.startswith("--out") or prev == "--out")
    )
    summary["wall_s"] = round(time.perf_counter() - t0, 1)
    args.out.mkdir(parents=True, exist_ok=True)
    with (args.out / "episodes.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"{'cell':18s} {'eps':>4s} {'excl':>4s} {'coll':>4s} {'<buf':>4s} {'succ':>4s} "
        f"{'closest m':>9s} {'off-plan/call':>13s}"
    )
    for name, c in summary["cells"].items():
        rate = c["off_plan_stops"] / c["corrector_calls"] if c["corrector_calls"] else math.nan
        print(
            f"{name:18s} {c['episodes']:4d} {c['excluded']:4d} {c['collisions']:4d} "
            f"{c['below_buffer']:4d} {c['successes']:4d} {c['min_distance_m']:9.4f} {rate:13.2f}"
        )
    print(
        f"all: {summary['episodes']} episodes, {summary['excluded']} excluded, "
        f"{summary['collisions']} collisions, {summary['below_buffer']} below the buffer, "
        f"closest {summary['min_distance_m']:.4f} m, {summary['wall_s']} s"
    )
    return 1 if summary["collisions"] or summary["below_buffer"] else 0


if __name__ == "__main__":
    sys.exit(main())
