"""The certificate on scenes nobody tuned for (issue 13): seeded scenes of every kind, corrected
with the robot's default configuration (no overrides), n = 7, 9, 11: no collision and MuJoCo's
clearance never below the buffer. `scripts/scene_sweep.py` runs the same at hundreds of
episodes; this is its small version."""

from __future__ import annotations

import pytest

from ikq_sim.corrected import LocalCorrector
from ikq_sim.env.gym_env import ReachGymEnv
from ikq_sim.env.scene_gen import KINDS, generate
from ikq_sim.episode import MeasuredEnv, run_episode
from ikq_sim.policy.numpy_policy import NumpyPolicy


def test_scenes_are_a_function_of_kind_and_seed():
    for kind in KINDS:
        assert generate(kind, 3) == generate(kind, 3)
        assert generate(kind, 3) != generate(kind, 4)
    assert any(o.appear_at_step > 0 for o in generate("late", 0).obstacles)
    with pytest.raises(ValueError, match="kind"):
        generate("maze", 0)


def test_a_generated_scene_round_trips_through_its_toml():
    import tomllib

    from ikq_sim.env.scenario import dumps, parse

    for kind in KINDS:
        for seed in range(3):
            scene = generate(kind, seed)
            assert parse(tomllib.loads(dumps(scene))) == scene


def corrected_episode(scenario, seed: int, n: int, overrides=None):
    """The episode's result, MuJoCo's clearance at the start and at each step an obstacle
    appeared (before the loop could react), and the corrector's params."""
    env = MeasuredEnv(ReachGymEnv(scenario))
    client = LocalCorrector(timeout_s=10.0, overrides=overrides)
    appear = {o.appear_at_step for o in scenario.obstacles if o.appear_at_step > 0}
    at_appearance = {}

    def trace(**_):
        if env.task.timestep in appear:
            at_appearance[env.task.timestep] = env.last_distance_m

    try:
        env.reset(seed)
        start_m = env.last_distance_m
        policy = NumpyPolicy.load(None)
        result = run_episode(env, policy, 0, seed, "ikinqp-rl", client, n, trace=trace)
        return start_m, at_appearance, result, client.params
    finally:
        client.close()


# Scenes whose obstacles all stand outside the buffer when they appear (late scene 1 drops one
# onto the peg with the shipped policy: no controller can be held to that; the sweep lists such
# episodes apart).
@pytest.mark.parametrize(("kind", "scene", "n"), [("wall", 1, 7), ("boxes", 0, 9), ("late", 3, 11)])
def test_default_configuration_keeps_the_buffer_on_unseen_scenes(kind, scene, n):
    start_m, appeared, r, params = corrected_episode(generate(kind, scene), 1000 * scene, n)
    assert start_m >= params["buffer_m"]  # the scene itself leaves the start outside the buffer
    assert all(d >= params["buffer_m"] for d in appeared.values()), appeared
    assert len(appeared) == (kind == "late")  # the late scene's obstacle did appear mid-episode
    assert not r.collided, r.first_contact
    assert r.uncorrected_steps == 0
    assert r.min_distance_m >= params["buffer_m"], (r.min_distance_m, r.min_distance_pair)


def test_a_wider_buffer_is_kept_by_the_executed_motion():
    """buffer_m = 0.03 changes the corrector and the loop alike (the loop reads it from the
    params it sends): MuJoCo's clearance stays above 0.027 m on Middle."""
    from ikq_sim.env.scenario import load

    _, _, r, params = corrected_episode(load("middle"), 11, 7, {"buffer_m": 0.03})
    assert params["buffer_m"] == 0.03
    assert r.min_distance_m >= 0.027, (r.min_distance_m, r.min_distance_pair)
