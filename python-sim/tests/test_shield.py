"""The shield mode (issue 18's comparison) and the scenes with people: the module's decision,
an episode in each mode of each shipped people scene (on a tuning seed), and the obstacles'
own bounds reaching the safe modes."""

from __future__ import annotations

import ikinqp
import numpy as np
import pytest

from ikq_sim.corrected import LocalCorrector
from ikq_sim.env.gym_env import ReachGymEnv
from ikq_sim.env.scenario import load
from ikq_sim.episode import MeasuredEnv, run_episode
from ikq_sim.policy.load import load_policy

PEOPLE = ("reach-across", "handover", "moving-box")
ARM_AT_REST_RAD_S = 0.05  # as the orchestrator's report counts it
SEED = 10_000  # a tuning seed: the evaluation seeds 0-99 are for results/people


def _forearm(a, b, moving=True):
    o = {"id": "forearm", "kind": "capsule", "a_m": a, "b_m": b, "radius_m": 0.04}
    if moving:
        o |= {"a_velocity_m_s": [0.0, 0.0, 0.0], "b_velocity_m_s": [0.0, 0.0, 0.0]}
    return o


def test_the_shield_runs_the_policy_in_free_space_and_brakes_for_a_person_within_reach():
    c = ikinqp.Corrector()
    q = np.asarray(load("train").initial_q_rad)
    lead = np.zeros(7)
    lead[0] = 0.01
    free = c.shield(q, np.zeros(7), q + lead)
    assert free.action == "intended" and free.verified
    assert np.allclose(free.setpoint_rad, q + lead)
    eef = np.asarray(c.fk(q)["links"][-1]["position_m"])
    person = _forearm((eef + [-0.1, 0.2, 0]).tolist(), (eef + [0.1, 0.2, 0]).tolist())
    fast = c.shield(q, np.full(7, 0.3), q + lead, [person], obstacle_speed_m_s=2.0)
    assert fast.action == "brake" and not fast.verified
    # braking leads against the motion, within the set-point limit
    assert np.all(fast.setpoint_rad - q < 0)
    assert np.all(np.abs(fast.setpoint_rad - q) <= c.params()["setpoint_limit_rad"] + 1e-12)
    # the same capsule without a velocity is a fixed thing: no speed bound applies to it
    fixed = _forearm(person["a_m"], person["b_m"], moving=False)
    assert c.shield(q, np.zeros(7), q + lead, [fixed], obstacle_speed_m_s=2.0).action == "intended"


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"setpoint": "far"}, "setpoint_rad[0]"),
        ({"qd0": "nan"}, "qd0_rad_s[2]"),
        ({"obstacle_speed_m_s": 11.0}, "obstacle_speed_m_s"),
        ({"tracking_model": "velocity"}, "params.tracking_model"),
    ],
)
def test_a_bad_shield_request_names_its_field(kwargs, field):
    c = ikinqp.Corrector()
    q = np.asarray(load("train").initial_q_rad)
    qd, setpoint = np.zeros(7), q.copy()
    if kwargs.pop("setpoint", None):
        setpoint = q + 0.2
    if kwargs.pop("qd0", None):
        qd[2] = np.nan
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        c.shield(q, qd, setpoint, **kwargs)


def test_an_obstacle_measured_faster_than_its_bound_is_refused_by_both_safe_modes():
    """SAFE-14: a velocity above the obstacle's own bound, or the parameters' where it declares
    none, breaks the assumption a plan would hold under: refused, naming the field."""
    c = ikinqp.Corrector()
    q = np.asarray(load("train").initial_q_rad)
    qd = np.zeros(7)
    fast = _forearm([-0.3, 0.3, 1.0], [-0.3, 0.1, 1.0]) | {
        "a_velocity_m_s": [0.0, -3.0, 0.0],
        "b_velocity_m_s": [0.0, -1.0, 0.0],
    }
    field = r"scene\.obstacles\[0\]\.a_velocity_m_s"
    with pytest.raises(ValueError, match=field + ".*params.obstacle_speed_m_s"):
        c.correct(q, qd, q, [fast])
    with pytest.raises(ValueError, match=field + ".*its max_speed_m_s"):
        c.shield(q, qd, q, [fast | {"max_speed_m_s": 2.5}])
    declared = fast | {"max_speed_m_s": 3.0, "max_accel_m_s2": 10.0}
    assert c.correct(q, qd, q, [declared]).status in ("ok", "truncated", "evading")
    assert c.shield(q, qd, q, [declared]).action in ("intended", "brake")
    with pytest.raises(ValueError, match=r"max_speed_m_s.*only for a moving obstacle"):
        still = _forearm([-0.3, 0.3, 1.0], [-0.3, 0.1, 1.0], False)
        c.correct(q, qd, q, [still | {"max_speed_m_s": 1.0}])


@pytest.fixture(scope="module")
def policy():
    return load_policy(None)


@pytest.mark.parametrize("name", PEOPLE)
def test_each_people_scene_end_to_end_in_the_safe_modes(name, policy):
    """The policy alone runs into the person; corrected it does not; shielded, the arm is at
    rest at any contact (the shield's guarantee: it can only stop)."""
    env = MeasuredEnv(ReachGymEnv(load(name)))
    alone = run_episode(env, policy, 0, SEED, "baseline")
    assert alone.collided, "the scene tests something"
    corrected = run_episode(env, policy, 0, SEED, "ikinqp-rl", LocalCorrector(), 2)
    assert not corrected.collided, corrected.first_contact
    assert corrected.uncorrected_steps == 0
    shielded = run_episode(env, policy, 0, SEED, "shield", LocalCorrector())
    assert shielded.corrector_calls == shielded.steps
    assert shielded.interventions + shielded.uncorrected_steps == shielded.steps
    if shielded.collided:
        assert shielded.first_contact_arm_speed_rad_s < ARM_AT_REST_RAD_S, shielded
