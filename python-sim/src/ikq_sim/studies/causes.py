"""Why the corrected policy ends away from the goal at the paper's n = 7: one change at a time
against the paper's configuration, on tuning seeds and with no obstacle (`train`), so nothing
but the way a proposal becomes motion differs from the policy alone.

Variants: the policy alone (baseline); the paper's Algorithm 1 (n = 7 of 11, clip +-0.2 rad,
q1 = q0 + a); fewer points per proposal (n); the proposal scaled (q1 = q0 + s a: the trained
action moves the set-point 0.05 a per step, so a held for 0.5 s moves the arm about 0.35 a at
damping ratio 0.25, not a); a tighter clip; and the arm's controller critically damped (ratio 1,
robosuite's default, in the simulator and in the corrector's model alike; the policy was trained
at 0.25). Per variant: success at the episode's end and at any step, the share ended at the
reward termination (each with its Wilson 95 % interval) and the median final distance from peg
tip to goal.

    .venv/bin/python scripts/causes.py                  # 9 variants x 20 episodes, ~8 min
    .venv/bin/python scripts/causes.py --episodes 5 --out /tmp/causes

Writes results/causes/summary.json and table.md. Episodes run locally, two processes (the
policy, the simulator and the corrector in-process, the `ikinqp` module, in each).
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ikq_sim.stats import rate_record, rate_text
from ikq_sim.studies import write

TUNING_SEED = 10000  # tuning seeds 10000-10099: never evaluation (0-99) or calibration (20000+)


@dataclass(frozen=True)
class Variant:
    name: str
    mode: str = "ikinqp-rl"
    n: int = 7
    proposal_scale: float = 1.0
    clip_rad: float = 0.2
    damping_ratio: float | None = None  # None: the paper's (task_model.DAMPING_RATIO)


VARIANTS = (
    Variant("policy alone (baseline)", mode="baseline"),
    Variant("paper: n 7, clip 0.2, q1 = q0 + a"),
    Variant("n 1", n=1),
    Variant("n 3", n=3),
    Variant("proposal 0.5 a", proposal_scale=0.5),
    Variant("proposal 2 a", proposal_scale=2.0),
    Variant("clip 0.1", clip_rad=0.1),
    Variant("damping ratio 1", damping_ratio=1.0),
    Variant("policy alone, damping ratio 1", mode="baseline", damping_ratio=1.0),
)


class ScaledPolicy:
    """The policy with its arm action multiplied by `scale` (the gripper's left alone)."""

    def __init__(self, policy, scale: float):
        self.policy, self.scale = policy, scale

    def act(self, obs):
        a = np.array(self.policy.act(obs), dtype=np.float64)
        a[:7] *= self.scale
        return a


def run_variant(args: tuple[Variant, str, int, int]) -> dict:
    from ikq_sim import task_model
    from ikq_sim.env.scenario import load
    from ikq_sim.episode import LocalEpisodes
    from ikq_sim.policy.numpy_policy import NumpyPolicy

    v, scenario, seed, episodes = args
    damping = task_model.DAMPING_RATIO if v.damping_ratio is None else v.damping_ratio
    local = LocalEpisodes(
        load(scenario),
        overrides={"action_clip_rad": v.clip_rad, "controller_damping_ratio": damping},
        policy=ScaledPolicy(NumpyPolicy.load(), v.proposal_scale),
        damping_ratio=damping,
    )
    env = local.env
    goal = np.asarray(env.task.scenario.goal_m)
    rows = []
    t0 = time.perf_counter()
    for i in range(episodes):
        r = local.run(seed + i, v.mode, v.n, episode=i)
        rows.append(
            {
                "seed": seed + i,
                "success": r.success,
                "success_any_step": r.success_any_step,
                "goal_terminated": r.goal_terminated,
                "collided": r.collided,
                "final_distance_m": float(np.linalg.norm(env.task.peg_tip_m() - goal)),
                "steps": r.steps,
            }
        )

    def rate(key: str) -> dict:
        return rate_record(rows, key)

    return {
        "variant": v.name,
        "config": {**v.__dict__, "damping_ratio": damping},
        "episodes": len(rows),
        "success": rate("success"),
        "success_any_step": rate("success_any_step"),
        "goal_terminated": rate("goal_terminated"),
        "collisions": rate("collided"),
        "final_distance_m_p50": float(np.median([r["final_distance_m"] for r in rows])),
        "wall_s": time.perf_counter() - t0,
        "episode_rows": rows,
    }


def table(cells: list[dict]) -> str:
    pct = rate_text
    lines = [
        "| variant | success at end % [95 % CI] | at any step % | ended at the goal % "
        "| final distance p50 (mm) | episodes |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for c in cells:
        lines.append(
            f"| {c['variant']} | {pct(c['success'])} | {pct(c['success_any_step'])} "
            f"| {pct(c['goal_terminated'])} | {1e3 * c['final_distance_m_p50']:.1f} "
            f"| {c['episodes']} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None, repo: Path | None = None) -> int:
    """`repo`: the checkout whose results/ it writes (default: the working directory)."""
    repo = repo or Path.cwd()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scenario", default="train", help="shipped name or TOML path")
    ap.add_argument("--episodes", type=int, default=20, help="episodes per variant")
    ap.add_argument("--seed", type=int, default=TUNING_SEED, help="episode i uses seed + i")
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--out", type=Path, default=repo / "results" / "causes")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error("--episodes must be at least 1")
    jobs = [(v, args.scenario, args.seed, args.episodes) for v in VARIANTS]
    cells = []
    with ProcessPoolExecutor(max_workers=args.processes) as pool:
        for cell in pool.map(run_variant, jobs):
            cells.append(cell)
            s = cell["success"]
            print(
                f"causes: {cell['variant']}: success {s['count']}/{cell['episodes']}, "
                f"ended at the goal {cell['goal_terminated']['count']}, "
                f"{cell['wall_s']:.0f} s",
                file=sys.stderr,
            )
    summary = {
        "scenario": args.scenario,
        "seeds": [args.seed, args.seed + args.episodes],
        "cells": cells,
    }
    write(args.out, summary, table(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
