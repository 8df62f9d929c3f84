"""Gymnasium view of the reach task: a flat low-dimensional observation and the action (one
joint-position delta per joint and the gripper: 8-D for a 7-joint arm)."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np

from ikq_sim import task_model
from ikq_sim.env.reach_env import ReachPegEnv
from ikq_sim.env.scenario import Scenario


def observation(env: ReachPegEnv) -> np.ndarray:
    """The task's observation of `env` now (`observation_of`). Cameras are out of reach of a
    2-core CPU; see docs/simulation.md."""
    goal = np.asarray(env.scenario.goal_m)
    return observation_of(
        env.arm_q(), env.arm_qd(), env.eef_m(), env.peg_tip_m(), goal, env.peg_grasped()
    )


def observation_of(q, qd, eef_m, tip_m, goal_m, grasped: bool) -> np.ndarray:
    """Joint positions (n) and velocities (n), eef (3), peg tip (3), goal (3), goal - tip (3),
    peg grasped (1): the one layout, measured (`observation`) or imagined
    (`ikq_sim.detour.imagine`)."""
    tip, goal = np.asarray(tip_m), np.asarray(goal_m)
    return np.concatenate([q, qd, eef_m, tip, goal, goal - tip, [float(grasped)]]).astype(
        np.float32
    )


class ReachGymEnv(gym.Env):
    """`reset(seed=...)` seeds the initial-state noise. Training curriculum only (evaluation uses
    the scenario's own start): with probability `start_spread_prob` an episode starts with joint 1
    moved by a uniform offset in `start_offset_rad` = (lo, hi), so starts spread along the way to
    the goal and the saturating reach reward has a gradient to follow; with probability
    `goal_start_prob` it starts on the way from the scenario's start to `goal_start_q_rad` (a
    configuration inside the reward termination): at start + u (goal - start), u ~ U(0, 1), each
    joint then moved by U(-goal_start_noise_rad, goal_start_noise_rad), so the learner meets the
    termination, and the configurations that lead there, early (a reverse curriculum).
    `damping_ratio`: the arm controller's (default the paper's; scripts/causes.py varies it)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenario: Scenario,
        start_offset_rad: tuple[float, float] = (0.0, 0.0),
        start_spread_prob: float = 0.0,
        goal_start_q_rad: np.ndarray | None = None,
        goal_start_prob: float = 0.0,
        goal_start_noise_rad: float = 0.0,
        damping_ratio: float = task_model.DAMPING_RATIO,
    ):
        self.task = ReachPegEnv(scenario, damping_ratio=damping_ratio)
        self.start_offset_rad = start_offset_rad
        self.start_spread_prob = start_spread_prob
        self.goal_start_q_rad = goal_start_q_rad
        self.goal_start_prob = goal_start_prob if goal_start_q_rad is not None else 0.0
        self.goal_start_noise_rad = goal_start_noise_rad
        arm = self.task.arm
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(arm.action_dim,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(
            -np.inf, np.inf, shape=(arm.obs_dim,), dtype=np.float32
        )
        self._rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.task.seed_episode(int(self._rng.integers(2**31)))
        self.task.reset()
        d = self.task.mj_data
        moved = False
        if self.goal_start_prob > 0 and self._rng.uniform() < self.goal_start_prob:
            start = np.asarray(self.task.scenario.initial_q_rad)
            way = self._rng.uniform() * (np.asarray(self.goal_start_q_rad) - start)
            noise = self._rng.uniform(-1, 1, size=len(start)) * self.goal_start_noise_rad
            d.qpos[self.task.arm_qpos_idx] = start + way + noise
            moved = True
        elif self.start_spread_prob > 0 and self._rng.uniform() < self.start_spread_prob:
            d.qpos[self.task.arm_qpos_idx[0]] += self._rng.uniform(*self.start_offset_rad)
            moved = True
        if moved:
            mujoco.mj_forward(self.task.mj_model, d)
            self.task.sync_arm_controller()  # else the first step pulls it back to the reset pose
        return observation(self.task), {}

    def step(self, action):
        _, reward, done, info = self.task.step(np.asarray(action, dtype=np.float64))
        truncated = self.task.timestep >= self.task.horizon
        terminated = bool(done and not truncated)
        info = dict(info)
        info["is_success"] = bool(self.task._check_success())
        info["collided"] = self.task.monitor.collided
        return observation(self.task), float(reward), terminated, truncated, info
