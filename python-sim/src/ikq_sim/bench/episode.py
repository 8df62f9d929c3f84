"""Where an episode's wall time goes, beside the bare simulator, measured in one run.

    .venv/bin/python scripts/bench_episode.py --episodes 5

For each seed, the same number of steps three ways, interleaved:
- bare: `ReachGymEnv.step(policy.act(obs))`, the shipped policy, nothing measured;
- baseline: the evaluation's episode (`ikq_sim.episode.run_episode`, mode `baseline`): MuJoCo's
  distance after every step and contacts at every physics substep;
- corrected: `run_episode` in mode `ikinqp-rl` (n = 2) with the corrector in-process
  (`LocalCorrector`), which adds the corrections.
Prints the medians per step and the ratios to bare (issue 15's goal: an episode ≤ 1.25× bare).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--scenario", default="middle")
    p.add_argument("--seed", type=int, default=10000, help="tuning seeds by default")
    args = p.parse_args(argv)

    from ikq_sim.env.gym_env import ReachGymEnv
    from ikq_sim.env.scenario import load
    from ikq_sim.episode import LocalEpisodes
    from ikq_sim.modes import Mode

    scenario = load(args.scenario)
    local = LocalEpisodes(scenario)
    policy = local.policy
    bare_env = ReachGymEnv(scenario)
    per_step: dict[str, list[float]] = {"bare": [], "baseline": [], "corrected": []}
    for seed in range(args.seed, args.seed + args.episodes):
        t0 = time.perf_counter()
        r = local.run(seed, Mode.BASELINE)
        per_step["baseline"].append((time.perf_counter() - t0) / r.steps)
        obs, _ = bare_env.reset(seed=seed)
        t0 = time.perf_counter()
        for _ in range(r.steps):
            obs, *_ = bare_env.step(policy.act(obs))
        per_step["bare"].append((time.perf_counter() - t0) / r.steps)
        t0 = time.perf_counter()
        rc = local.run(seed, Mode.CORRECTED, 2)
        per_step["corrected"].append((time.perf_counter() - t0) / rc.steps)
        last = {k: f"{1e3 * v[-1]:.2f}" for k, v in per_step.items()}
        print(
            f"seed {seed}: bare {last['bare']} ms/step, baseline {last['baseline']}, corrected "
            f"{last['corrected']}",
            file=sys.stderr,
        )
    bare = float(np.median(per_step["bare"]))
    print("| episode | ms per step (median) | × bare |\n|---|---:|---:|")
    for name, values in per_step.items():
        med = float(np.median(values))
        print(f"| {name} | {1e3 * med:.2f} | {med / bare:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
