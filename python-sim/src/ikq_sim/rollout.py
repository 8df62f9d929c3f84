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
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ikq_sim import task_model

MODES = ("baseline", "ikinqp-rl")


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
    corrector_calls: int = 0
    corrector_p50_ms: float = math.nan
    corrector_p99_ms: float = math.nan
    corrector_wait_s: float = 0.0
    interventions: int = 0
    failsafe: int = 0
    truncated: int = 0
    held: int = 0
    uncorrected_steps: int = 0  # simulator steps driven by the policy's own action
    latencies_ms: list = field(default_factory=list, repr=False)  # every correction round trip


class MeasuredEnv:
    """The gym env plus MuJoCo's clearance after every reset and step (the honest measure)."""

    def __init__(self, env):
        self.env = env
        self.sim = env.sim
        self.min_distance_m = math.inf
        self.min_pair = ""
        self.last_distance_m = math.inf
        self.last_pair = ""
        self.steps = 0

    def _measure(self):
        self.last_distance_m, pair = self.sim.min_distance_m()
        self.last_pair = pair
        if self.last_distance_m < self.min_distance_m:
            self.min_distance_m, self.min_pair = self.last_distance_m, pair

    def reset(self, seed):
        self.min_distance_m, self.min_pair, self.steps = math.inf, "", 0
        obs, info = self.env.reset(seed=seed)
        self._measure()
        return obs, info

    def step(self, action):
        out = self.env.step(action)
        self.steps += 1
        self._measure()
        return out


def run_episode(
    env: MeasuredEnv,
    policy,
    episode: int,
    seed: int,
    mode: str = "baseline",
    client=None,
    n_points: int = 7,
    trace=None,
) -> EpisodeResult:
    """One episode: `baseline` sends the policy's action straight to the simulator;
    `ikinqp-rl` corrects every proposal first (Algorithm 1, see `ikq_sim.corrected`).
    `trace(**fields)`, if given, is called after every simulator step."""
    from ikq_sim.corrected import CorrectionStats, run_corrected

    t0 = time.perf_counter()
    obs, _ = env.reset(seed)
    stats = CorrectionStats()
    uncorrected = 0
    if mode == "baseline":
        done = False
        while not done:
            action = policy.act(obs)
            q0 = env.sim.arm_q()
            obs, _, terminated, truncated, _ = env.step(action)
            uncorrected += 1
            done = terminated or truncated
            if trace is not None:
                target = q0 + np.clip(action[:7], -1.0, 1.0) * task_model.ACTION_SCALE_RAD
                trace(
                    source="policy",
                    proposed_q_rad=target,
                    executed_q_rad=target,
                    status="",
                    latency_ms=0.0,
                    certificate_m=float("nan"),
                    scene_version=0,
                )
    else:
        stats = run_corrected(env, policy, client, n_points, obs, trace)
    sim = env.sim
    mon = sim.monitor
    lat = np.asarray(stats.latencies_ms)
    return EpisodeResult(
        episode=episode,
        seed=seed,
        collided=mon.collided,
        first_contact=mon.first_pair,
        first_contact_kind=mon.first_kind,
        first_contact_time_s=mon.first_time_s,
        success=bool(sim._check_success()),
        min_distance_m=env.min_distance_m,
        min_distance_pair=env.min_pair,
        steps=env.steps,
        sim_s=env.steps * sim.control_timestep,
        wall_s=time.perf_counter() - t0,
        corrector_calls=stats.calls,
        corrector_p50_ms=float(np.percentile(lat, 50)) if lat.size else math.nan,
        corrector_p99_ms=float(np.percentile(lat, 99)) if lat.size else math.nan,
        corrector_wait_s=stats.wait_s,
        interventions=stats.corrected,
        failsafe=stats.failsafe,
        truncated=stats.truncated,
        held=stats.held,
        uncorrected_steps=uncorrected,
        latencies_ms=list(stats.latencies_ms),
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
