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


def corrected_episode(scenario, seed: int, n: int, corrector_bin, overrides=None):
    env = MeasuredEnv(ReachGymEnv(scenario))
    client = LocalCorrector(corrector_bin, timeout_s=10.0, overrides=overrides)
    try:
        env.reset(seed)
        start_m = env.last_distance_m
        result = run_episode(env, NumpyPolicy.load(None), 0, seed, "ikinqp-rl", client, n)
        return start_m, result, client.params
    finally:
        client.close()


@pytest.mark.parametrize(("kind", "scene", "n"), [("wall", 1, 7), ("boxes", 0, 9), ("late", 1, 11)])
def test_default_configuration_keeps_the_buffer_on_unseen_scenes(kind, scene, n, corrector_bin):
    start_m, r, params = corrected_episode(generate(kind, scene), 1000 * scene, n, corrector_bin)
    assert start_m >= params["buffer_m"]  # the scene itself leaves the start outside the buffer
    assert not r.collided, r.first_contact
    assert r.uncorrected_steps == 0
    assert r.min_distance_m >= params["buffer_m"], (r.min_distance_m, r.min_distance_pair)


def test_a_wider_buffer_is_kept_by_the_executed_motion(corrector_bin):
    """buffer_m = 0.03 changes the corrector and the loop alike (the loop reads it from the
    params it sends): MuJoCo's clearance stays above 0.027 m on Middle."""
    from ikq_sim.env.scenario import load

    _, r, params = corrected_episode(load("middle"), 11, 7, corrector_bin, {"buffer_m": 0.03})
    assert params["buffer_m"] == 0.03
    assert r.min_distance_m >= 0.027, (r.min_distance_m, r.min_distance_pair)
