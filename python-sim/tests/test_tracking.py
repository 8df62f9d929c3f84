"""SAFE-9: under `tracking_model = "pd"` the corrector's points are where MuJoCo's arm actually
goes when the worker commands their set-points (the certificate covers the executed motion);
under the first-order `velocity` model the arm lags and overshoots its points."""

from __future__ import annotations

import numpy as np
import pytest

from ikq_sim import task_model
from ikq_sim.corrected import LocalCorrector, hold_action
from ikq_sim.env.gym_env import ReachGymEnv
from ikq_sim.env.scenario import load


def tracking_errors(corrector_bin, model: str) -> np.ndarray:
    env = ReachGymEnv(load("train"))
    env.reset(seed=3)
    sim = env.sim
    q_hold = sim.arm_q()
    for _ in range(5):  # let the reset transient settle
        env.step(hold_action(q_hold, sim.arm_q()))
    rng = np.random.default_rng(0)
    client = LocalCorrector(corrector_bin, timeout_s=10.0)
    errors = []
    try:
        for _ in range(6):
            q0, qd0 = sim.arm_q(), sim.arm_qd()
            reply = client.solve(
                {
                    "q0_rad": q0.tolist(),
                    "qd0_rad_s": qd0.tolist(),
                    "q1_rad": (q0 + rng.uniform(-0.2, 0.2, 7)).tolist(),
                    "params": {"tracking_model": model},
                }
            )
            assert reply is not None and reply["status"] != "rejected", reply
            for point in reply["points"][1:8]:
                delta = np.asarray(point["setpoint_rad"]) - sim.arm_q()
                arm = np.clip(delta / task_model.ACTION_SCALE_RAD, -1.0, 1.0)
                env.step(np.r_[arm, 1.0])
                errors.append(np.abs(sim.arm_q() - np.asarray(point["q_rad"])).max())
    finally:
        client.close()
    return np.asarray(errors)


@pytest.fixture(scope="module")
def errors(corrector_bin):
    return {m: tracking_errors(corrector_bin, m) for m in ("pd", "velocity")}


def test_pd_points_are_where_mujoco_takes_the_arm(errors):
    pd = errors["pd"]
    assert len(pd) == 42
    # Open loop over 7 steps (the set-points were planned from predicted states): errors grow a
    # little; measured median 1.8e-3, max 5.0e-3 rad, against 0.052 and 0.15 rad for `velocity`.
    assert np.median(pd) < 3e-3 and pd.max() < 1e-2, (np.median(pd), pd.max())


def test_the_velocity_model_does_not_describe_the_arm(errors):
    assert np.median(errors["velocity"]) > 10 * np.median(errors["pd"]), errors
