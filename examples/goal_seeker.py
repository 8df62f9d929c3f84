"""A second policy that knows nothing of obstacles: a scripted task-space P-controller that moves
the peg tip straight towards the goal (damped least squares on the tip's Jacobian, by finite
differences of the corrector's own forward kinematics, `ikinqp.Corrector.eef_pose`). Nothing is
learned; it reads only the reach task's observation (joint positions, peg tip, goal).

`make(robot)` is the factory an experiment names as `policy = "goal_seeker:make"` (with this
directory on PYTHONPATH), e.g. `experiments/goal-seeker.toml`:

    PYTHONPATH=examples ikq-orchestrator run --experiment experiments/goal-seeker.toml
"""

from __future__ import annotations

import ikinqp
import numpy as np
from ikq_sim import arms, task_model

GAIN = 0.5  # share of the tip's error asked for per step
DAMPING_M = 0.05  # damped least squares: the Jacobian's singular values below this are damped
FD_STEP_RAD = 1e-5  # finite-difference step of the Jacobian


class GoalSeeker:
    """For an arm of `dof` joints, whose observation (ikq_sim.env.gym_env.observation_of) is
    q (dof), qd (dof), eef (3), peg tip (3), goal (3), goal - tip (3), grasped (1)."""

    def __init__(self, robot: str) -> None:
        self.core = ikinqp.Corrector(robot)
        self.dof = self.core.dof
        n = self.dof
        self.q, self.tip, self.goal = (
            slice(0, n),
            slice(2 * n + 3, 2 * n + 6),
            slice(2 * n + 6, 2 * n + 9),
        )
        self.tip_local_m = task_model.peg_tip_local_m()

    def tip_m(self, q: np.ndarray) -> np.ndarray:
        position, rotation = self.core.eef_pose(q)
        return position + rotation @ self.tip_local_m

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=float)
        q, tip, goal = obs[self.q], obs[self.tip], obs[self.goal]
        here = self.tip_m(q)
        step = FD_STEP_RAD * np.eye(self.dof)
        jacobian = np.stack(
            [(self.tip_m(q + step[i]) - here) / FD_STEP_RAD for i in range(self.dof)],
            axis=1,
        )
        error = GAIN * (goal - tip)
        inner = jacobian @ jacobian.T + DAMPING_M**2 * np.eye(3)
        dq = jacobian.T @ np.linalg.solve(inner, error)
        arm = np.clip(dq / task_model.ACTION_SCALE_RAD, -1.0, 1.0)
        return np.r_[arm, 1.0]  # the gripper stays closed on the peg


def make(robot: str) -> GoalSeeker:
    """For any arm the task runs (the corrector's model of it gives the kinematics)."""
    if robot not in arms.arm_names():
        raise ValueError(f"goal_seeker: robot {robot!r} is not one of {arms.arm_names()}")
    return GoalSeeker(robot)
