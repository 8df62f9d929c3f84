"""The shipped policy runs in numpy and equals Stable-Baselines3's deterministic prediction;
a short training run writes a checkpoint that loads. Needs the [train] extra (CI installs it)."""

from __future__ import annotations

from importlib import resources

import numpy as np
import pytest

from ikq_sim.env.gym_env import OBS_DIM
from ikq_sim.policy.numpy_policy import NumpyPolicy, from_sb3

sb3 = pytest.importorskip("stable_baselines3", reason="needs the [train] extra")


def observations(n=64, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, OBS_DIM)).astype(np.float32)


def assert_same_actions(model, policy):
    for obs in observations():
        expected, _ = model.predict(obs, deterministic=True)
        np.testing.assert_allclose(policy.act(obs), expected, atol=1e-5)


def test_shipped_numpy_policy_equals_sb3():
    src = resources.files("ikq_sim") / "policy" / "reach_sac.zip"
    with resources.as_file(src) as path:
        model = sb3.SAC.load(path, device="cpu")
    assert_same_actions(model, NumpyPolicy.load())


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
