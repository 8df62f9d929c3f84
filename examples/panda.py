"""The second arm: the Franka Panda (its robosuite gripper holding the same peg) in the Middle
condition, in-process through `ikq_sim.SafetyWrapper`. Nothing was trained for it here, so it
runs the seeded random walk of `random_policy.py`: once alone and once corrected, the same seed
for both, and prints whether MuJoCo saw a contact at any physics substep.

    .venv/bin/python examples/panda.py --seed 3
"""

from __future__ import annotations

import argparse
import sys

from random_policy import make


def run(env, policy, seed: int) -> tuple[bool, float]:
    """One episode; (collided, closest MuJoCo distance over its steps)."""
    policy.reset(seed)
    obs, _ = env.reset(seed=seed)
    task = env.unwrapped.task
    done, closest = False, float("inf")
    while not done:
        obs, _, terminated, truncated, _ = env.step(policy.act(obs))
        done = terminated or truncated
        closest = min(closest, task.min_distance_m()[0])
    return task.monitor.collided, closest


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scenario", default="panda-middle")
    args = p.parse_args(argv)

    from ikq_sim import SafetyWrapper
    from ikq_sim.env.gym_env import ReachGymEnv
    from ikq_sim.env.scenario import load

    scenario = load(args.scenario)
    policy = make(scenario.robot)
    for label, env in (
        ("alone", ReachGymEnv(scenario)),
        ("corrected", SafetyWrapper(ReachGymEnv(scenario))),
    ):
        collided, closest = run(env, policy, args.seed)
        print(
            f"{scenario.name} ({scenario.robot}) seed {args.seed} {label}: collided={collided} "
            f"closest={closest:.4f} m"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
