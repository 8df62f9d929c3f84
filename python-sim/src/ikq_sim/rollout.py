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
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ikq_sim.episode import EpisodeResult, MeasuredEnv, run_episode

MODES = ("baseline", "ikinqp-rl")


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
        "corrector_calls": sum(r.corrector_calls for r in results),
        "interventions": sum(r.interventions for r in results),
        "failsafe": sum(r.failsafe for r in results),
        "held": sum(r.held for r in results),
        "corrector_wait_share": (
            sum(r.corrector_wait_s for r in results) / sum(r.wall_s for r in results)
            if n
            else math.nan
        ),
    }


def write_outputs(out: Path, results: list[EpisodeResult], summary: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with (out / "episodes.csv").open("w", newline="") as f:
        w = csv.DictWriter(
            f,
            fieldnames=[k for k in asdict(results[0]) if k != "latencies_ms"]
            if results
            else ["episode"],
        )
        w.writeheader()
        for r in results:
            row = asdict(r)
            row.pop("latencies_ms")
            w.writerow(row)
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
        help="baseline: the policy alone; ikinqp-rl: every proposal corrected by a local "
        "ikq-corrector (Algorithm 1)",
    )
    p.add_argument(
        "--n-points",
        type=int,
        default=7,
        help="ikinqp-rl: corrected points executed per proposal after the start point "
        "(paper: 7 of 11; 11 = all, capped at the 10 new points)",
    )
    p.add_argument(
        "--corrector-bin",
        type=Path,
        default=None,
        help="ikinqp-rl: the ikq-corrector binary (default: IKQ_CORRECTOR_BIN or "
        "target/{release,debug})",
    )
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="ikinqp-rl: override a corrector parameter (JSON value, e.g. buffer_m=0.03 or "
        "tracking_model='\"velocity\"'); unset ones are the robot's defaults "
        "(`ikq-corrector params`)",
    )
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0, help="episode i uses seed + i")
    p.add_argument("--out", type=Path, default=None, help="output directory (default: runs/...)")
    p.add_argument("--policy", type=Path, default=None, help="policy .npz (default: shipped)")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    if args.episodes <= 0:
        p.error("--episodes must be > 0")
    if not 1 <= args.n_points <= 11:
        p.error("--n-points must be in 1..=11 (the corrector returns t1/dt = 10 new points)")
    args.overrides = {}
    for item in args.param:
        key, sep, value = item.partition("=")
        if not sep:
            p.error(f"--param {item!r}: expected KEY=VALUE")
        try:
            args.overrides[key] = json.loads(value)
        except json.JSONDecodeError:
            args.overrides[key] = value  # a bare string, e.g. tracking_model=pd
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
    client = None
    if args.mode == "ikinqp-rl":
        from ikq_sim.corrected import LocalCorrector, find_corrector_binary

        try:
            client = LocalCorrector(
                args.corrector_bin or find_corrector_binary(), overrides=args.overrides
            )
        except (FileNotFoundError, OSError, ValueError, subprocess.CalledProcessError) as e:
            print(f"ikq-rollout: {e}", file=sys.stderr)
            return 2
    out = args.out or Path("runs") / f"rollout-{args.mode}-{time.strftime('%Y%m%d-%H%M%S')}"
    summaries = []
    for scenario in scenarios:
        env = MeasuredEnv(ReachGymEnv(scenario))
        results = []
        bar = tqdm(
            range(args.episodes),
            disable=args.no_progress,
            unit="ep",
            dynamic_ncols=True,
            desc=f"{scenario.name}/{args.mode}",
        )
        for i in bar:
            results.append(
                run_episode(env, policy, i, args.seed + i, args.mode, client, args.n_points)
            )
            bar.set_postfix(
                collisions=sum(r.collided for r in results),
                successes=sum(r.success for r in results),
            )
        summary = summarize(scenario.name, args.mode, results)
        write_outputs(out / scenario.name if len(scenarios) > 1 else out, results, summary)
        summaries.append(summary)
    if client is not None:
        client.close()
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
