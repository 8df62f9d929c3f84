"""A policy nobody trained: a seeded random walk of actions. Each step keeps 90 % of the last
action and adds U(-0.25, 0.25) per joint, so the arm wanders far (alone, it hits the table or the
block in 3 of 8 Middle episodes, seeds 0-7), unlike independent draws, which average out.

`make(robot)` is the factory an experiment names as `policy = "random_policy:make"` (with this
directory on PYTHONPATH); the worker calls `reset(seed)` before every episode, so an episode
depends only on its seed, whichever worker runs it.
"""

from __future__ import annotations

import numpy as np

KEEP = 0.9  # share of the last action kept each step
STEP = 0.25  # bound of the uniform change added each step


class RandomPolicy:
    """`action_dim`: the arm's joint-position deltas and the gripper, last."""

    def __init__(self, action_dim: int = 8) -> None:
        self.action_dim = action_dim
        self.reset(0)

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.action = np.zeros(self.action_dim)

    def act(self, obs: np.ndarray) -> np.ndarray:
        change = self.rng.uniform(-STEP, STEP, self.action_dim)
        self.action = np.clip(KEEP * self.action + change, -1.0, 1.0)
        self.action[-1] = 1.0  # keep the gripper closed on the peg
        return self.action.copy()


def make(robot: str) -> RandomPolicy:
    """For any arm the task runs (its joint count sets the action)."""
    from ikq_sim import arms

    return RandomPolicy(arms.arm(robot).action_dim)
