"""The shipped policy runs in numpy and equals Stable-Baselines3's deterministic prediction;
a short training run writes a checkpoint that loads. Needs the [train] extra (CI installs it)."""

from __future__ import annotations

from importlib import resources

import numpy as np
import pytest

from ikq_sim.policy.numpy_policy import SHIPPED_POLICIES, NumpyPolicy, from_sb3
from ikq_sim.task_model import OBS_DIM

sb3 = pytest.importorskip("stable_baselines3", reason="needs the [train] extra")


def observations(n=64, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, OBS_DIM)).astype(np.float32)


def assert_same_actions(model, policy):
    for obs in observations():
        expected, _ = model.predict(obs, deterministic=True)
        np.testing.assert_allclose(policy.act(obs), expected, atol=1e-5)


@pytest.mark.parametrize("robot", sorted(SHIPPED_POLICIES))
def test_shipped_numpy_policy_equals_sb3(robot):
    """Each robot's shipped actor is the SB3 model shipped beside it (critics and all)."""
    zip_name = SHIPPED_POLICIES[robot].replace(".npz", ".zip")
    src = resources.files("ikq_sim") / "policy" / zip_name
    with resources.as_file(src) as path:
        model = sb3.SAC.load(path, device="cpu")
    assert_same_actions(model, NumpyPolicy.load(robot=robot))


def test_the_learner_is_paid_the_absorbing_goal_value_only_at_the_reward_termination():
    from ikq_sim.policy.train import learner_reward

    assert learner_reward(1.0, True, None, 50.0) == 50.0
    assert learner_reward(0.9, False, None, 50.0) == 0.9  # near the goal, still going
    assert learner_reward(-66.0, False, -1.0, 50.0) == -1.0  # the floor clips the penalty
    assert learner_reward(-66.0, False, None, None) == -66.0  # the environment's own reward
    assert learner_reward(1.0, True, -1.0, None) == 1.0  # goal value off: Appendix E's 1.0


def test_the_goal_configuration_ends_an_episode_and_curriculum_starts_lead_there():
    import mujoco

    from ikq_sim.env.gym_env import ReachGymEnv
    from ikq_sim.env.scenario import load
    from ikq_sim.policy.train import goal_configuration

    scenario = load("train")
    start = np.asarray(scenario.initial_q_rad)
    q = goal_configuration(ReachGymEnv(scenario).task)
    env = ReachGymEnv(scenario, goal_start_q_rad=q, goal_start_prob=1.0)
    ways = []
    for seed in (1, 2, 3):
        env.reset(seed=seed)
        way = env.task.arm_q() - start
        u = way @ (q - start) / np.sum((q - start) ** 2)
        np.testing.assert_allclose(way, u * (q - start), atol=1e-12)  # on the segment
        ways.append(u)
    assert all(0 <= u <= 1 for u in ways) and len(set(ways)) == 3
    # at the goal configuration itself, holding still ends the episode at the termination
    d = env.task.mj_data
    d.qpos[env.task.arm_qpos_idx] = q
    mujoco.mj_forward(env.task.mj_model, d)
    env.task.sync_arm_controller()
    _, reward, terminated, truncated, _ = env.step(np.r_[np.zeros(7), 1.0])
    assert (reward, terminated, truncated) == (1.0, True, False)
    # the scenario's own start is far from it: the plain env does not terminate there
    plain = ReachGymEnv(scenario)
    plain.reset(seed=1)
    assert not plain.step(np.r_[np.zeros(7), 1.0])[2]


def test_short_training_writes_a_checkpoint_that_loads(tmp_path):
    from ikq_sim.policy.train import main

    out = tmp_path / "train"
    assert (
        main(
            [
                "--steps",
                "300",
                "--learning-starts",
                "100",
                "--checkpoint-every",
                "150",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    model = sb3.SAC.load(out / "latest.zip", device="cpu")
    assert model.num_timesteps == 300
    assert (out / "latest_replay.pkl").exists()
    rows = (out / "progress.csv").read_text().splitlines()
    assert rows[0].split(",") == [
        "steps",
        "success_rate_50",
        "goal_termination_rate_50",
        "return_50",
        "wall_s",
    ]
    assert [r.split(",")[0] for r in rows[1:]] == ["150", "300"]
    exported = NumpyPolicy.load(out / "policy.npz")
    assert_same_actions(model, exported)
    np.testing.assert_allclose(
        exported.act(observations(1)[0]), from_sb3(model).act(observations(1)[0]), atol=1e-6
    )
    # resuming continues from the checkpoint
    assert (
        main(
            [
                "--steps",
                "400",
                "--learning-starts",
                "100",
                "--checkpoint-every",
                "100",
                "--out",
                str(out),
                "--resume",
                "--no-progress",
            ]
        )
        == 0
    )
    assert sb3.SAC.load(out / "latest.zip", device="cpu").num_timesteps == 400
