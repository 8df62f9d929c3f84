"""Capsule obstacles (a forearm) end to end in one process: MuJoCo places the capsule where the
corrector is told it is, and corrected execution keeps the arm out of it."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from ikq_sim.corrected import LocalCorrector, visible_obstacles
from ikq_sim.env.gym_env import ReachGymEnv
from ikq_sim.env.scenario import Capsule, Waypoint, load
from ikq_sim.episode import MeasuredEnv, run_episode
from ikq_sim.policy.load import load_policy

# a forearm lying across the path from the start to the target, where `middle`'s block stands
FOREARM = Capsule(
    id="forearm",
    a_m=(-0.36, 0.06, 0.92),
    b_m=(-0.09, 0.07, 0.95),
    radius_m=0.045,
    xy_jitter_m=(0.02, 0.02),
)


def forearm_scenario():
    return dataclasses.replace(load("middle"), name="forearm", obstacles=(FOREARM,))


def test_mujoco_places_the_capsule_where_the_corrector_is_told():
    gym = ReachGymEnv(forearm_scenario())
    task = gym.task
    for seed in (0, 1):
        gym.reset(seed=seed)
        (wire,) = visible_obstacles(gym)
        (geom,) = [
            g
            for g in range(task.mj_model.ngeom)
            if task.mj_model.geom_bodyid[g] == task.obstacle_body_ids[0]
            and task.mj_model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
            and task.mj_model.geom_contype[g] != 0
        ]
        radius, half_length = task.mj_model.geom_size[geom][:2]
        center = task.mj_data.geom_xpos[geom]
        axis = task.mj_data.geom_xmat[geom].reshape(3, 3)[:, 2]
        assert radius == pytest.approx(wire["radius_m"])
        np.testing.assert_allclose(center - axis * half_length, wire["a_m"], atol=1e-9)
        np.testing.assert_allclose(center + axis * half_length, wire["b_m"], atol=1e-9)


def test_the_corrector_never_sees_the_arm_farther_from_the_forearm_than_mujoco_does():
    """Along an episode that runs into the forearm: wherever the corrector's closest pair is
    the forearm, its distance is at most MuJoCo's from the arm's meshes to the capsule (the
    robot's capsules enclose its meshes)."""
    gym = ReachGymEnv(forearm_scenario())
    task, policy = gym.task, load_policy(None)
    core = LocalCorrector().core("kinova3")
    obs, _ = gym.reset(seed=0)
    geom = [
        g
        for g in range(task.mj_model.ngeom)
        if task.mj_model.geom_bodyid[g] == task.obstacle_body_ids[0]
    ]
    compared, fromto = [], np.zeros(6)
    done = False
    while not done:
        ours, pair = core.clearance(task.arm_q(), visible_obstacles(gym))
        if pair.endswith("|forearm"):
            measured = min(
                mujoco.mj_geomDistance(task.mj_model, task.mj_data, int(r), g, 0.5, fromto)
                for r in task.scene_geoms.robot_geoms
                for g in geom
            )
            assert ours <= measured + 1e-6
            compared.append(measured)
        obs, _, terminated, truncated, _ = gym.step(policy.act(obs))
        done = terminated or truncated or task.monitor.collided
    assert compared and min(compared) < 0.05


def test_corrected_execution_keeps_the_arm_out_of_a_forearm_the_policy_runs_into():
    policy = load_policy(None)
    alone = run_episode(MeasuredEnv(ReachGymEnv(forearm_scenario())), policy, 0, 0, "baseline")
    assert alone.collided and "forearm" in alone.first_contact
    result = run_episode(
        MeasuredEnv(ReachGymEnv(forearm_scenario())), policy, 0, 0, "ikinqp-rl", LocalCorrector(), 2
    )
    assert not result.collided, result.first_contact
    assert result.uncorrected_steps == 0
    assert result.min_distance_m > 0


def moving_forearm_scenario():
    """The forearm swept into the path from 0.2 m beside it during the first half second (at up
    to 0.63 m/s and 3.95 m/s²), then held there: the corrector sees it move (SAFE-14)."""
    aside = dataclasses.replace(
        FOREARM,
        a_m=(FOREARM.a_m[0], FOREARM.a_m[1] + 0.2, FOREARM.a_m[2]),
        b_m=(FOREARM.b_m[0], FOREARM.b_m[1] + 0.2, FOREARM.b_m[2]),
        max_speed_m_s=0.7,
        max_accel_m_s2=4.0,
        path=(Waypoint(step=10, pose_m=(FOREARM.a_m, FOREARM.b_m)),),
    )
    return dataclasses.replace(load("middle"), name="moving-forearm", obstacles=(aside,))


def test_corrected_execution_keeps_the_arm_out_of_a_forearm_moving_into_its_path():
    policy = load_policy(None)
    alone = run_episode(
        MeasuredEnv(ReachGymEnv(moving_forearm_scenario())), policy, 0, 0, "baseline"
    )
    assert alone.collided and "forearm" in alone.first_contact
    result = run_episode(
        MeasuredEnv(ReachGymEnv(moving_forearm_scenario())),
        policy,
        0,
        0,
        "ikinqp-rl",
        LocalCorrector(),
        2,
    )
    assert not result.collided, result.first_contact
    assert result.uncorrected_steps == 0
    assert result.min_distance_m > 0
