"""A policy nobody trained: a seeded random walk of actions. Each step keeps 90 % of the last
action and adds U(-0.25, 0.25) per joint, so the arm wanders far (alone, it hits the table or the
block in 3 of 8 Middle episodes, seeds 0-7), unlike independent draws, which average out.

`make(robot)` is the factory an experiment names as `policy = "random_policy:make"` (with this
directory on PYTHONPATH); the worker calls `reset(seed)` before every episode, so an episode
depends only on its seed, whichever worker runs it.
"""

from __future__ import annotations

import numpy as np

ACTION_DIM = 8  # 7 joint-position deltas and the gripper (the reach task's action)


KEEP = 0.9  # share of the last action kept each step
STEP = 0.25  # bound of the uniform change added each step


class RandomPolicy:
    def __init__(self) -> None:
        self.reset(0)

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.action = np.zeros(ACTION_DIM)

    def act(self, obs: np.ndarray) -> np.ndarray:
        change = self.rng.uniform(-STEP, STEP, ACTION_DIM)
        self.action = np.clip(KEEP * self.action + change, -1.0, 1.0)
        self.action[7] = 1.0  # keep the gripper closed on the peg
        return self.action.copy()


def make(robot: str) -> RandomPolicy:
    from ikq_sim import task_model

    if len(task_model.arm(robot).joints) != ACTION_DIM - 1:  # 7 joint deltas and the gripper
        raise ValueError(f"random_policy: no action layout for robot {robot!r}")
    return RandomPolicy()
