"""ikq_sim.SafetyWrapper: Algorithm 1 inside env.step. The evaluation loop (run_corrected) is
the same execution, so an episode through the wrapper is the episode the workers run."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from ikq_sim import SafetyWrapper
from ikq_sim.corrected import STOP_REASONS, LocalCorrector
from ikq_sim.env.gym_env import ReachGymEnv
from ikq_sim.env.scenario import load
from ikq_sim.policy.load import load_policy


class SeededRandom:
    """A policy nobody trained (as examples/random_policy.py)."""

    def __init__(self, seed: int):
        self.rng = np.random.default_rng(seed)

    def act(self, obs):
        a = self.rng.uniform(-1, 1, 8)
        a[7] = 1.0
        return a


def test_random_actions_through_the_wrapper_never_touch_anything():
    env = SafetyWrapper(ReachGymEnv(load("middle")), n_points=2)
    policy = SeededRandom(3)
    obs, _ = env.reset(seed=3)
    done, steps = False, 0
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy.act(obs))
        c = info["correction"]
        assert c["status"] in ("ok", "truncated", "failsafe", "timeout", "rejected")
        assert c["stopped"] in STOP_REASONS and 0 <= c["executed_points"] <= 2
        steps += max(c["executed_points"], 1)
        done = terminated or truncated
    task = env.unwrapped.task
    assert task.timestep == steps == task.horizon
    assert not task.monitor.collided, task.monitor.first_pair
    assert env.stats.calls >= steps / 2 and env.stats.executed_points + env.stats.held == steps


def test_the_wrapper_runs_the_episode_the_workers_run():
    """Given the policy, the wrapper's episode is the evaluation's, detours included; without
    it, the evaluation's with detours off."""
    from ikq_sim.episode import MeasuredEnv, run_episode

    policy = load_policy(None)
    for overrides, given in (({}, policy), ({"detour": "off"}, None)):
        measured = MeasuredEnv(ReachGymEnv(load("partial-block")))
        corrector = LocalCorrector(overrides=overrides)
        result = run_episode(measured, policy, 0, 5, "ikinqp-rl", corrector, 2)
        q_eval = measured.task.arm_q()

        env = SafetyWrapper(
            ReachGymEnv(load("partial-block")), LocalCorrector(), n_points=2, policy=given
        )
        obs, _ = env.reset(seed=5)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(policy.act(obs))
            done = terminated or truncated
        assert env.stats.calls == result.corrector_calls
        assert np.array_equal(env.unwrapped.task.arm_q(), q_eval)
        if given is not None:
            assert result.detours_started >= 1  # the case it exercises
            assert env.stats.detour.started == result.detours_started


def test_an_env_without_an_adapter_is_refused_and_n_points_is_checked():
    with pytest.raises(TypeError, match="arm: SafetyWrapper reads and drives the arm"):
        SafetyWrapper(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="n_points"):
        SafetyWrapper(ReachGymEnv(load("train")), n_points=12)


def test_n_points_is_bounded_by_the_points_of_one_correction():
    """t1_s / dt_s + 1 points (the orchestrator's rule too): 21 at t1_s = 1.0, 6 at 0.25."""
    env = ReachGymEnv(load("train"))
    long = LocalCorrector(overrides={"t1_s": 1.0})
    assert SafetyWrapper(env, long, n_points=21).n_points == 21
    with pytest.raises(ValueError, match=r"n_points must be in 1..=21"):
        SafetyWrapper(env, long, n_points=22)
    short = LocalCorrector(overrides={"t1_s": 0.25})
    with pytest.raises(ValueError, match=r"n_points must be in 1..=6"):
        SafetyWrapper(env, short, n_points=11)
    with pytest.raises(ValueError, match=r"n_points must be in 1..=11"):
        SafetyWrapper(env, LocalCorrector(), n_points=0)
