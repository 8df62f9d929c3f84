"""The calibration's hit test (`ikq_sim.studies.calibration`, `scripts/calibrate.py`) against
MuJoCo's own contacts: a block it says the obstacle-free path would touch is touched when the
episode is run with the block there, and a block beside the path is not."""

from __future__ import annotations

import dataclasses

import numpy as np

from ikq_sim.env.gym_env import ReachGymEnv
from ikq_sim.env.scenario import load
from ikq_sim.policy.numpy_policy import NumpyPolicy
from ikq_sim.studies import calibration


def baseline_collides(scenario, seed, policy) -> bool:
    gym = ReachGymEnv(scenario)
    obs, _ = gym.reset(seed=seed)
    done = False
    while not done:
        obs, _, terminated, truncated, _ = gym.step(policy.act(obs))
        done = terminated or truncated
    return gym.task.monitor.collided


def test_the_hit_test_agrees_with_an_episode_run_with_the_block_there():
    cal = calibration
    policy = NumpyPolicy.load()
    scenario = load("far-away")
    (path,) = cal.record_paths(scenario, [7], policy, stride=1)
    assert np.all(path["offsets"][0][2] == 0.0)
    hit = cal.HitTest(scenario, [path])
    block = scenario.obstacles[0]
    xpos = hit.paths[0][0]  # robot geom centres at every recorded substep
    on_path = xpos[len(xpos) // 2, -1]  # a robot geom's centre halfway along the path
    beside = np.asarray(block.center_m)  # the file's far-away place
    for center, expected in ((on_path, True), (beside, False)):
        center = center - path["offsets"][0]  # the seed's jitter moves it back here
        assert hit.hits(0, center) is expected
        moved = dataclasses.replace(block, center_m=tuple(center))
        assert baseline_collides(dataclasses.replace(scenario, obstacles=(moved,)), 7, policy) is (
            expected
        )
