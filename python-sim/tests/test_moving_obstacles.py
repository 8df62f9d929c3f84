"""Obstacles that move along waypoints (issue 18's first part): the scenario's path is checked
naming the field, and MuJoCo moves the obstacle along it at every physics substep, where the
robot's perception then reports it."""

from __future__ import annotations

import copy
import itertools
import re

import mujoco
import numpy as np
import pytest

from ikq_sim import task_model
from ikq_sim.corrected import visible_obstacles
from ikq_sim.env.gym_env import ReachGymEnv
from ikq_sim.env.scenario import Capsule, ScenarioError, dumps, parse

DT = task_model.CONTROL_DT_S

# a forearm that appears at step 2 and sweeps 0.2 m in y by step 12 (0.4 m/s on average, at most
# π/2 times that, 0.63 m/s; at most π²/2 · 0.2 m / (0.5 s)² = 3.95 m/s²), turning a little
DOC = {
    "name": "sweep",
    "target": {"center_m": [-0.225, 0.2, 0.825], "half_extents_m": [0.03, 0.03, 0.025]},
    "obstacles": [
        {
            "id": "forearm",
            "kind": "capsule",
            "a_m": [-0.35, -0.15, 1.05],
            "b_m": [-0.1, -0.15, 1.05],
            "radius_m": 0.04,
            "appear_at_step": 2,
            "max_speed_m_s": 0.7,
            "max_accel_m_s2": 4.0,
            "path": [
                {"step": 12, "a_m": [-0.35, 0.05, 1.05], "b_m": [-0.1, 0.05, 1.05]},
                # turned 0.2 rad about a vertical axis through a (the length kept)
                {
                    "step": 20,
                    "a_m": [-0.35, 0.05, 1.05],
                    "b_m": [-0.10498335553968957, 0.0996673326987653, 1.05],
                },
            ],
        },
        {
            "id": "block",
            "center_m": [0.2, -0.3, 0.9],
            "half_extents_m": [0.03, 0.03, 0.03],
            "max_speed_m_s": 0.35,
            "max_accel_m_s2": 2.0,
            "path": [{"step": 10, "center_m": [0.2, -0.2, 0.9]}],
        },
    ],
}


def _with(edit):
    doc = copy.deepcopy(DOC)
    edit(doc["obstacles"][0])
    return doc


def _profile(u):
    """The cosine time profile, independently of the library: at rest at both waypoints."""
    u = min(max(u, 0.0), 1.0)
    return (1 - np.cos(np.pi * u)) / 2


def _expected(w0, w1, t0, t1, t):
    """Independent interpolation between two waypoints."""
    f = _profile((t - t0) / (t1 - t0))
    return np.asarray(w0) + f * (np.asarray(w1) - np.asarray(w0))


def _expected_ends(t):
    """The forearm's ends at t (independently of the library): its centre linear between
    waypoints, its axis the normalised blend, its length kept."""
    w = DOC["obstacles"][0]
    poses = [(2, w["a_m"], w["b_m"])] + [(p["step"], p["a_m"], p["b_m"]) for p in w["path"]]
    (t0, a0, b0), (t1, a1, b1) = (
        next((u, v) for u, v in itertools.pairwise(poses) if t <= v[0])
        if t <= poses[-1][0]
        else (poses[-1], poses[-1])
    )
    a0, b0, a1, b1 = map(np.asarray, (a0, b0, a1, b1))
    f = 0.0 if t1 == t0 else _profile((t - t0) / (t1 - t0))
    center = (a0 + b0) / 2 + f * ((a1 + b1) / 2 - (a0 + b0) / 2)
    d0, d1 = (b0 - a0) / np.linalg.norm(b0 - a0), (b1 - a1) / np.linalg.norm(b1 - a1)
    axis = d0 + f * (d1 - d0)
    axis /= np.linalg.norm(axis)
    half = np.linalg.norm(b0 - a0) / 2
    return center - half * axis, center + half * axis


def test_the_path_reads_back_and_interpolates_between_waypoints():
    s = parse(DOC)
    forearm, block = s.obstacles
    assert isinstance(forearm, Capsule) and forearm.moves and forearm.max_speed_m_s == 0.7
    import tomllib

    assert parse(tomllib.loads(dumps(s))) == s
    w = DOC["obstacles"][0]
    for t in (0.0, 2.0, 4.5, 7.0, 12.0):
        now = forearm.at(t)
        np.testing.assert_allclose(now.a_m, _expected(w["a_m"], w["path"][0]["a_m"], 2, 12, t))
        np.testing.assert_allclose(now.b_m, _expected(w["b_m"], w["path"][0]["b_m"], 2, 12, t))
    np.testing.assert_allclose(forearm.at(50).b_m, w["path"][1]["b_m"])  # held after the last
    for t in (13.0, 16.0, 19.5):  # turning: the length is kept
        now = forearm.at(t)
        np.testing.assert_allclose(np.linalg.norm(np.subtract(now.b_m, now.a_m)), 0.25)
        np.testing.assert_allclose(np.c_[now.a_m, now.b_m].T, np.asarray(_expected_ends(t)))
    np.testing.assert_allclose(block.at(5).center_m, [0.2, -0.25, 0.9])


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda o: o.pop("max_speed_m_s"), "obstacles[0].max_speed_m_s: a moving obstacle"),
        (lambda o: o.update(max_speed_m_s=3.0), "obstacles[0].max_speed_m_s"),
        (lambda o: o.update(max_speed_m_s=0.6), "path[0].step: reaching this waypoint takes 0.628"),
        (lambda o: o.pop("max_accel_m_s2"), "obstacles[0].max_accel_m_s2: a moving obstacle"),
        (lambda o: o.update(max_accel_m_s2=-1), "obstacles[0].max_accel_m_s2"),
        (lambda o: o.update(max_accel_m_s2=3.9), "path[0].step: reaching this waypoint takes 3.95"),
        (lambda o: o["path"][1].update(step=12), "obstacles[0].path[1].step"),
        (lambda o: o["path"][0].update(step=2), "obstacles[0].path[0].step"),
        (
            lambda o: o["path"][0].update(b_m=[0.0, 0.05, 1.05]),
            "obstacles[0].path[0].b_m: the capsule keeps",
        ),
        (lambda o: o["path"][0].update(center_m=[0, 0, 1]), "obstacles[0].path[0]: unknown field"),
        (lambda o: o["path"][0].pop("a_m"), "obstacles[0].path[0].a_m: missing"),
        (lambda o: o.update(path=[{"step": 12}] * 65), "obstacles[0].path: expected at most 64"),
    ],
)
def test_a_bad_path_is_refused_naming_the_field(edit, field):
    with pytest.raises(ScenarioError, match=re.escape(field)):
        parse(_with(edit))


def test_a_static_obstacle_declares_no_speed():
    doc = copy.deepcopy(DOC)
    doc["obstacles"][1].pop("path")
    with pytest.raises(
        ScenarioError, match=r"obstacles\[1\].max_speed_m_s: only a moving obstacle"
    ):
        parse(doc)


def test_mujoco_moves_the_obstacle_along_its_path_and_perception_reports_where():
    """At every control step the capsule's geom is where the path puts it (the episode's jitter
    added), perception reports exactly that with the velocity MuJoCo moved it at, and no point
    moved faster than declared."""
    scenario = parse(_with(lambda o: o.update(xy_jitter_m=[0.02, 0.02])))
    gym = ReachGymEnv(scenario)
    task = gym.task
    gym.reset(seed=4)
    m, d = task.mj_model, task.mj_data
    body = task.obstacle_body_ids[0]
    (geom,) = [
        g
        for g in range(m.ngeom)
        if m.geom_bodyid[g] == body
        and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
        and m.geom_contype[g]
    ]
    shift = task.obstacle_shifts_m[0]
    assert abs(shift[0]) <= 0.02 and abs(shift[1]) <= 0.02 and shift[2] == 0.0
    last = older = None
    for step in range(1, 24):
        gym.step(np.r_[np.zeros(7), 1.0])
        ends = [
            d.geom_xpos[geom] + sign * d.geom_xmat[geom].reshape(3, 3)[:, 2] * m.geom_size[geom][1]
            for sign in (-1, 1)
        ]
        if step < 2:
            assert d.geom_xpos[geom][2] < -1.0  # parked until it appears
            assert all(o["id"] != "forearm" for o in visible_obstacles(gym))
            continue
        a, b = _expected_ends(d.time / DT)
        np.testing.assert_allclose(ends[0], a + shift, atol=1e-9)
        np.testing.assert_allclose(ends[1], b + shift, atol=1e-9)
        (reported,) = [o for o in visible_obstacles(gym) if o["id"] == "forearm"]
        np.testing.assert_allclose(reported["a_m"], ends[0], atol=1e-9)
        np.testing.assert_allclose(reported["b_m"], ends[1], atol=1e-9)
        if last is not None:
            fastest = max(np.linalg.norm(e - p) for e, p in zip(ends, last, strict=True)) / DT
            assert fastest <= DOC["obstacles"][0]["max_speed_m_s"] + 1e-9
            if older is not None:  # the velocity changes no faster than declared
                hardest = max(
                    np.linalg.norm(e - 2 * p + o) / DT**2
                    for e, p, o in zip(ends, last, older, strict=True)
                )
                assert hardest <= DOC["obstacles"][0]["max_accel_m_s2"] + 1e-9
            # the velocity perception reports is MuJoCo's motion over the last step (SAFE-14)
            for end, before, key in zip(
                ends, last, ("a_velocity_m_s", "b_velocity_m_s"), strict=True
            ):
                np.testing.assert_allclose(reported[key], (end - before) / DT, atol=1e-7)
            # and the bounds the corrector plans it under: the declared speed, twice the
            # declared acceleration (the mean velocity lags by up to half a step's; SAFE-14)
            declared = DOC["obstacles"][0]
            assert reported["max_speed_m_s"] == declared["max_speed_m_s"]
            assert reported["max_accel_m_s2"] == 2 * declared["max_accel_m_s2"]
        older, last = last, ends
