"""Your own scenario, in-process: write a scenario file (a box where you want it), load it with
the same parser the workers use, and run the shipped policy through `ikq_sim.SafetyWrapper`
(the corrector in this process; no services). Prints each step's correction, and whether MuJoCo
saw a contact at any physics substep.

    .venv/bin/python examples/own_scenario.py --seed 3
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

SCENARIO = """
name = "my-shelf"

[target]
center_m = [-0.225, 0.20, 0.825]
half_extents_m = [0.03, 0.03, 0.025]

[[obstacles]]
id = "shelf"
center_m = [-0.20, 0.08, 0.95]
half_extents_m = [0.12, 0.02, 0.08]
appear_at_step = 10

[initial]
q_rad = [0.55, 0.3, 0.0, 1.8, 0.0, 1.042, -1.5707963]
noise_rad = 0.02

[episode]
horizon_steps = 120
"""


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quiet", action="store_true", help="only the summary line")
    args = p.parse_args(argv)

    from ikq_sim import SafetyWrapper
    from ikq_sim.env.gym_env import ReachGymEnv
    from ikq_sim.env.scenario import load
    from ikq_sim.policy.load import load_policy

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "my-shelf.toml"
        path.write_text(SCENARIO)
        scenario = load(str(path))  # errors name the field, e.g. obstacles[0].half_extents_m
    env = SafetyWrapper(ReachGymEnv(scenario))
    policy = load_policy(None)
    obs, _ = env.reset(seed=args.seed)
    done, step, lowest = False, 0, float("inf")
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        done = terminated or truncated
        c = info["correction"]
        step += c["executed_points"] or 1
        lowest = min(lowest, c["certificate_m"]) if c["executed_points"] else lowest
        if not args.quiet:
            print(
                f"step {step:3d}: {c['status']:9s} {c['executed_points']} points, certificate "
                f"{c['certificate_m']:.4f} m, stopped: {c['stopped']}"
            )
    task = env.unwrapped.task
    print(
        f"{scenario.name} seed {args.seed}: collided={task.monitor.collided} "
        f"success={bool(task._check_success())} lowest certificate={lowest:.4f} m "
        f"corrector calls={env.stats.calls} held={env.stats.held}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
