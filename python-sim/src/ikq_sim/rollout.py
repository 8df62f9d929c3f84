"""`ikq-rollout`: run the shipped policy on a scenario and measure it with MuJoCo's own geometry.

Writes `episodes.csv` (one row per episode) and `summary.json` into --out. Collisions are read
from MuJoCo contacts at every physics substep; the closest distance comes from
`mj_geomDistance` on the simulator's collision geometry at every control step.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

MODES = ("baseline",)


@dataclass
class EpisodeResult:
    episode: int
    seed: int
    collided: bool
    first_contact: str
    first_contact_kind: str
    first_contact_time_s: float
    success: bool
    min_distance_m: float
    min_distance_pair: str
    steps: int
    sim_s: float
    wall_s: float


def run_episode(env, policy, episode: int, seed: int) -> EpisodeResult:
    """One baseline episode: the policy's action goes straight to the simulator."""
    t0 = time.perf_counter()
    obs, _ = env.reset(seed=seed)
    sim = env.sim
    best, best_pair = sim.min_distance_m()
    steps = 0
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(policy.act(obs))
        steps += 1
        dist, pair = sim.min_distance_m()
        if dist < best:
            best, best_pair = dist, pair
        done = terminated or truncated
    mon = sim.monitor
    return EpisodeResult(
        episode=episode,
        seed=seed,
        collided=mon.collided,
        first_contact=mon.first_pair,
        first_contact_kind=mon.first_kind,
        first_contact_time_s=mon.first_time_s,
        success=bool(sim._check_success()),
        min_distance_m=best,
        min_distance_pair=best_pair,
        steps=steps,
        sim_s=steps * sim.control_timestep,
        wall_s=time.perf_counter() - t0,
    )


def summarize(scenario: str, mode: str, results: list[EpisodeResult]) -> dict:
    n = len(results)
    collisions = sum(r.collided for r in results)
    successes = sum(r.success for r in results)
    return {
        "scenario": scenario,
        "mode": mode,
        "episodes": n,
        "collisions": collisions,
        "collision_rate": collisions / n if n else math.nan,
        "successes": successes,
        "success_rate": successes / n if n else math.nan,
        "min_distance_m": min((r.min_distance_m for r in results), default=math.nan),
        "mean_episode_s": float(np.mean([r.wall_s for r in results])) if n else math.nan,
        "mean_sim_s": float(np.mean([r.sim_s for r in results])) if n else math.nan,
    }


def write_outputs(out: Path, results: list[EpisodeResult], summary: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with (out / "episodes.csv").open("w", newline="") as f:
        w = csv.DictWriter(
            f, fieldnames=list(asdict(results[0]).keys()) if results else ["episode"]
        )
        w.writeheader()
        for r in results:
            w.writerow(asdict(r))
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        prog="ikq-rollout",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--scenario",
        required=True,
        action="append",
        help="shipped name (train, middle, partial-block, far-away) or a TOML path; "
        "repeat for several (each gets a sub-directory of --out)",
    )
    p.add_argument(
        "--mode",
        choices=MODES,
        default="baseline",
        help="baseline: the policy alone (the corrected mode runs through the services)",
    )
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0, help="episode i uses seed + i")
    p.add_argument("--out", type=Path, default=None, help="output directory (default: runs/...)")
    p.add_argument("--policy", type=Path, default=None, help="policy .npz (default: shipped)")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    if args.episodes <= 0:
        p.error("--episodes must be > 0")
    return args


def markdown_table(summaries: list[dict]) -> str:
    lines = [
        "| scenario | mode | episodes | collision % | task success % | closest distance (m) |"
        " mean episode (s) |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for s in summaries:
        cells = [
            s["scenario"],
            s["mode"],
            str(s["episodes"]),
            f"{100 * s['collision_rate']:.0f}",
            f"{100 * s['success_rate']:.0f}",
            f"{s['min_distance_m']:.4f}",
            f"{s['mean_episode_s']:.2f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    args = parse_args(argv)
    from tqdm import tqdm

    from ikq_sim.env.gym_env import ReachGymEnv
    from ikq_sim.env.scenario import ScenarioError, load
    from ikq_sim.policy.numpy_policy import NumpyPolicy

    try:
        scenarios = [load(s) for s in args.scenario]
    except ScenarioError as e:
        print(f"ikq-rollout: {e}", file=sys.stderr)
        return 2
    try:
        policy = NumpyPolicy.load(args.policy)
    except (OSError, KeyError, ValueError) as e:
        print(f"ikq-rollout: cannot load policy: {e}", file=sys.stderr)
        return 2
    out = args.out or Path("runs") / f"rollout-{args.mode}-{time.strftime('%Y%m%d-%H%M%S')}"
    summaries = []
    for scenario in scenarios:
        env = ReachGymEnv(scenario)
        results = []
        bar = tqdm(
            range(args.episodes),
            disable=args.no_progress,
            unit="ep",
            dynamic_ncols=True,
            desc=f"{scenario.name}/{args.mode}",
        )
        for i in bar:
            results.append(run_episode(env, policy, i, args.seed + i))
            bar.set_postfix(
                collisions=sum(r.collided for r in results),
                successes=sum(r.success for r in results),
            )
        summary = summarize(scenario.name, args.mode, results)
        write_outputs(out / scenario.name if len(scenarios) > 1 else out, results, summary)
        summaries.append(summary)
    table = markdown_table(summaries)
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text(table)
    if len(summaries) == 1:
        print(json.dumps(summaries[0]))
    print(table, end="")
    print(f"ikq-rollout: results in {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
