"""Collision and proximity metrics come from MuJoCo and catch what they must."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ikq_sim.env.reach_env import ReachPegEnv
from ikq_sim.env.scenario import parse

HOLD = np.r_[np.zeros(7), 1.0]


def make_env(obstacle_center=(0.0, 0.0, -5.0), target_center=(-0.225, 0.2, 0.825)):
    doc = {
        "name": "probe",
        "target": {"center_m": list(target_center), "half_extents_m": [0.03, 0.03, 0.025]},
        "obstacles": [
            {"id": "red", "center_m": list(obstacle_center), "half_extents_m": [0.03, 0.03, 0.03]}
        ],
        "initial": {"noise_rad": 0.0},
    }
    env = ReachPegEnv(parse(doc), seed=0)
    env.reset()
    return env


@pytest.fixture(scope="module")
def env():
    return make_env()


def test_peg_against_obstacle_placed_on_purpose_is_a_collision():
    probe = make_env()
    tip = probe.peg_tip_m()
    env = make_env(obstacle_center=tip + np.array([0.0, 0.0, -0.02]))
    env.step(HOLD)
    assert env.monitor.collided
    assert env.monitor.first_kind == "obstacle"
    assert "peg" in env.monitor.first_pair


def test_contact_between_control_steps_is_detected(env):
    """The obstacle touches the peg for a few substeps in the middle of one control step and
    is gone again before the step ends: a per-control-step check would miss it."""
    env.reset()
    bid = env.obstacle_body_ids[0]
    m = env.mj_model
    tip = env.peg_tip_m()
    original = env._pre_action
    substep = {"n": 0}

    def pre_action(action, policy_step=False):
        substep["n"] += 1
        if substep["n"] == 10:
            m.body_pos[bid] = tip + np.array([0.0, 0.0, -0.02])
        elif substep["n"] == 13:
            m.body_pos[bid] = np.array([0.0, 0.0, -5.0])
        original(action, policy_step)

    env._pre_action = pre_action
    try:
        env.step(HOLD)
    finally:
        env._pre_action = original
    assert m.body_pos[bid][2] == -5.0  # gone at the end of the control step
    assert env.monitor.collided
    assert env.monitor.contact_substeps >= 1


def test_touching_the_target_is_not_a_collision():
    probe = make_env()
    tip = probe.peg_tip_m()
    env = make_env(target_center=tip + np.array([0.0, 0.0, -0.02]))
    d = env.mj_data  # the reset's mj_forward found the contacts of the start state
    touching = [
        i
        for i in range(d.ncon)
        if d.contact[i].geom1 in env.scene_geoms.target_geoms
        or d.contact[i].geom2 in env.scene_geoms.target_geoms
    ]
    assert touching, "test setup: the peg must touch the target"
    env.step(HOLD)  # the target pushes the peg back out during the step
    assert not env.monitor.collided


def test_geom_distance_sign(env):
    env.reset()
    apart, _ = env.min_distance_m()
    assert apart > 0
    tip = env.peg_tip_m()
    bid = env.obstacle_body_ids[0]
    env.mj_model.body_pos[bid] = tip + np.array([0.0, 0.0, -0.02])
    mujoco.mj_forward(env.mj_model, env.mj_data)
    inside, pair = env.min_distance_m()
    assert inside <= 0
    assert "obstacle" in pair


def test_jitter_places_each_seeded_episode_and_perception_reports_where():
    from ikq_sim.corrected import visible_obstacles
    from ikq_sim.env.gym_env import ReachGymEnv
    from ikq_sim.env.scenario import load

    base = load("partial-block")
    jittered = base.obstacles[0].__class__(
        **{**base.obstacles[0].__dict__, "xy_jitter_m": (0.03, 0.02)}
    )
    import dataclasses

    gym = ReachGymEnv(dataclasses.replace(base, obstacles=(jittered,)))
    body = gym.task.obstacle_body_ids[0]
    seen = {}
    for seed in (1, 2, 1):
        gym.reset(seed=seed)
        placed = gym.task.mj_model.body_pos[body].copy()
        reported = visible_obstacles(gym)[0]["center_m"]
        np.testing.assert_array_equal(placed, reported)
        offset = placed - np.asarray(base.obstacles[0].center_m)
        assert abs(offset[0]) <= 0.03 and abs(offset[1]) <= 0.02 and offset[2] == 0.0
        if seed in seen:
            np.testing.assert_array_equal(seen[seed], placed)  # same seed, same place
        seen[seed] = placed
    assert not np.array_equal(seen[1], seen[2])
    # the start noise is drawn first: a jitter leaves each seed's start where it was
    plain = ReachGymEnv(base)
    plain.reset(seed=1)  # the jittered env's last episode
    np.testing.assert_array_equal(plain.task.arm_q(), gym.task.arm_q())
