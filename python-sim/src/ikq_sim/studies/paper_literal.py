"""What the paper's loop saw under the literal reading of Algorithm 1's line 8 (issue 38): the
action is q_c[i] - q_measured in radians, which robosuite's controller scales by 0.05, so the arm
lags its plan, and nothing checks the lagging motion (no off-plan stop, no lagged-step check):
the certificate covers the plan only, as in the paper. A study, not a mode: the product's
`execution = "paper-unscaled"` checks every lagging step before it is commanded, and this run
is that loop with its check taken out, in these processes only, to measure what the check does.

Middle at robosuite's 1000-step horizon (`experiments/scenarios/middle-50s.toml`), the paper's
configuration (`experiments/tuning-paper-reading-unscaled.toml`'s corrector settings: clip
+-0.2 rad, buffer 0.015 m, no detours), n = 4..11, tuning seeds 10000-10019 (never evaluation).
Per n: collisions (MuJoCo contacts), success at the end, episodes ended at the goal, timeouts,
the median time to the goal, MuJoCo's closest distance, each with the paper's n-tables beside.

    .venv/bin/python scripts/paper_literal.py                    # 160 episodes, ~10 min
    .venv/bin/python scripts/paper_literal.py --episodes 2 --n 7 --out /tmp/literal
    .venv/bin/python scripts/paper_literal.py --checked --n 7     # the product's loop, to compare

Writes summary.json (per cell, and every episode) and table.md into --out (default
results/tuning-paper-literal).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from ikq_sim.stats import rate_record, rate_text
from ikq_sim.studies import write

TUNING_SEED = 10000  # tuning seeds: never evaluation (0-99) or calibration (20000+)
EXPERIMENT = "experiments/tuning-paper-reading-unscaled.toml"
SCENARIO = "experiments/scenarios/middle-50s.toml"


class Unchecked:
    """The lagged-step check of `ikq_sim.corrected.LaggedStep` taken out: every step is let
    through (and, its being set, the loop's off-plan stop is skipped too)."""

    def __init__(self, robot: str, params: dict):
        pass

    def keeps_clear(self, q, qd, setpoint, obstacles) -> bool:
        return True


def run_cell(job: tuple[Path, int, int, int, bool]) -> dict:
    """One n: `episodes` corrected episodes from `seed` with the experiment's corrector
    settings, the lagging motion unchecked unless `checked`."""
    from ikq_sim import corrected
    from ikq_sim.env.scenario import load
    from ikq_sim.episode import LocalEpisodes
    from ikq_sim.modes import Mode

    repo, n, seed, episodes, checked = job
    if not checked:
        corrected.LaggedStep = Unchecked  # this process runs only this study
    overrides = tomllib.loads((repo / EXPERIMENT).read_text())["corrector"]
    local = LocalEpisodes(load(str(repo / SCENARIO)), overrides=overrides)
    rows, t0 = [], time.perf_counter()
    for i in range(episodes):
        r = local.run(seed + i, Mode.CORRECTED, n, episode=i)
        rows.append(
            {
                "seed": seed + i,
                "collided": r.collided,
                "first_contact": r.first_contact,
                "success": r.success,
                "goal_terminated": r.goal_terminated,
                "time_to_goal_s": None if math.isnan(r.time_to_goal_s) else r.time_to_goal_s,
                "min_distance_m": r.min_distance_m,
                "min_distance_pair": r.min_distance_pair,
                "steps": r.steps,
                "off_plan_stops": r.off_plan_stops,
            }
        )
    return summarize(n, rows, time.perf_counter() - t0)


def summarize(n: int, rows: list[dict], wall_s: float) -> dict:
    """A cell's counts and rates (Wilson 95 % intervals) from its episodes."""

    def rate(key: str) -> dict:
        return rate_record(rows, key)

    times = sorted(r["time_to_goal_s"] for r in rows if r["time_to_goal_s"] is not None)
    return {
        "n_points": n,
        "episodes": len(rows),
        "collisions": rate("collided"),
        "success": rate("success"),
        "goal_terminated": rate("goal_terminated"),
        "timeouts": sum(not r["goal_terminated"] for r in rows),
        "median_time_to_goal_s": times[len(times) // 2] if times else None,
        "min_distance_m": min(r["min_distance_m"] for r in rows),
        "wall_s": round(wall_s, 1),
        "episode_rows": rows,
    }


def table(cells: list[dict]) -> str:
    from ikq_sim import paper

    pct = rate_text

    lines = [
        "| n | collision % | success % at the end | ended at the goal % | timeouts "
        "| median time to goal (s) | closest (m) | paper 20 eps: collision % / success % |",
        "|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for c in cells:
        p = paper.N_SWEEP_20.get(c["n_points"])
        t = c["median_time_to_goal_s"]
        theirs = "—" if p is None else " / ".join("—" if v is None else f"{v}" for v in p)
        lines.append(
            f"| {c['n_points']} | {pct(c['collisions'])} | {pct(c['success'])} "
            f"| {pct(c['goal_terminated'])} | {c['timeouts']} of {c['episodes']} "
            f"| {'—' if t is None else f'{t:.1f}'} | {c['min_distance_m']:.4f} | {theirs} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None, repo: Path | None = None) -> int:
    """`repo`: the checkout whose experiments/ it reads and results/ it writes (default: the
    working directory)."""
    repo = repo or Path.cwd()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--n", default="4,5,6,7,8,9,10,11", help="points executed per correction")
    ap.add_argument("--episodes", type=int, default=20, help="episodes per n")
    ap.add_argument("--seed", type=int, default=TUNING_SEED, help="episode i uses seed + i")
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument(
        "--checked", action="store_true", help="keep the lagged-step check (the product's loop)"
    )
    ap.add_argument("--out", type=Path, default=repo / "results" / "tuning-paper-literal")
    args = ap.parse_args(argv)
    try:
        ns = [int(v) for v in args.n.split(",")]
    except ValueError:
        ap.error(f"--n: expected comma-separated whole numbers, got {args.n!r}")
    if args.episodes < 1 or any(n < 1 for n in ns):
        ap.error("--episodes and every --n must be at least 1")
    jobs = [(repo, n, args.seed, args.episodes, args.checked) for n in ns]
    cells = []
    with ProcessPoolExecutor(max_workers=args.processes) as pool:
        for c in pool.map(run_cell, jobs):
            cells.append(c)
            print(
                f"paper_literal: n = {c['n_points']}: {c['collisions']['count']} collisions, "
                f"{c['success']['count']}/{c['episodes']} successes, {c['timeouts']} timeouts, "
                f"closest {c['min_distance_m']:.4f} m, {c['wall_s']:.0f} s",
                file=sys.stderr,
            )
    summary = {
        "checked": args.checked,
        "experiment": EXPERIMENT,
        "scenario": SCENARIO,
        "seeds": [args.seed, args.seed + args.episodes],
        "cells": cells,
    }
    write(args.out, summary, table(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
