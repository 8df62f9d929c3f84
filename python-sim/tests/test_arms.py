"""The second arm (issue 16): the Panda's task, its poses, and corrected runs with 0 collisions.
The model checks against MuJoCo (FK, capsules, staleness) run for both arms in
test_robot_model.py."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ikq_sim import task_model
from ikq_sim.env.gym_env import ReachGymEnv
from ikq_sim.env.reach_env import ReachPegEnv
from ikq_sim.env.scenario import ScenarioError, dumps, load, parse
from ikq_sim.export import arm_poses
from ikq_sim.export import robot_model as exporter

TARGET = {"center_m": [-0.225, 0.2, 0.825], "half_extents_m": [0.03, 0.03, 0.025]}


@pytest.fixture(scope="module")
def envs():
    return {name: exporter.build_env(name) for name in sorted(task_model.ARMS)}


def test_the_pandas_poses_put_its_hand_where_the_kinovas_is(envs):
    kinova, panda = envs["kinova3"], envs["panda"]
    for name, q in {"initial": None, **task_model.PANDA.failsafe_q_rad}.items():
        q_panda = task_model.PANDA.initial_q_rad if q is None else q
        q_kinova = (
            task_model.KINOVA3.initial_q_rad
            if q is None
            else task_model.KINOVA3.failsafe_q_rad[name]
        )
        p_goal, r_goal = arm_poses.eef_pose(kinova, np.asarray(q_kinova))
        err = arm_poses.pose_error(panda, np.asarray(q_panda), p_goal, r_goal)
        # 6 decimals committed: within 1e-5 m and 1e-4 rad of the Kinova's pose
        assert np.abs(err[:3]).max() < 1e-5 and np.abs(err[3:]).max() < 1e-5, (name, err)


def test_both_arms_start_with_the_peg_grasped_and_clear_of_everything(envs):
    for name, env in envs.items():
        assert env.peg_grasped(), name
        distance, pair = env.min_distance_m()
        assert distance > 0.015, (name, distance, pair)


def test_scenarios_name_their_robot():
    kinova = parse({"name": "k", "target": TARGET})
    assert kinova.robot == "kinova3" and kinova.initial_q_rad == task_model.KINOVA3.initial_q_rad
    panda = load("panda-middle")
    assert panda.robot == "panda" and panda.initial_q_rad == task_model.PANDA.initial_q_rad
    assert parse(__import__("tomllib").loads(dumps(panda))) == panda
    for bad in ("baxter", ["panda"], 5, "p" * 10_000):
        with pytest.raises(
            ScenarioError, match=r"^robot: expected one of \['iiwa', 'jaco', 'kinova3', 'panda',"
        ) as e:
            parse({"name": "x", "robot": bad, "target": TARGET})
        assert len(str(e.value)) < 200  # a forged name of 10,000 characters is not echoed whole
    with pytest.raises(ScenarioError, match=r"initial.q_rad: expected a list of 7 numbers"):
        parse({"name": "x", "robot": "panda", "target": TARGET, "initial": {"q_rad": [0.0]}})


def test_the_panda_env_builds_its_own_arm_and_gripper():
    env = ReachPegEnv(load("panda-train"), seed=0)
    env.reset()
    robot = env.robots[0]
    assert type(robot.robot_model).__name__ == "Panda"
    assert type(robot.gripper["right"]).__name__ == "PandaGripper"
    names = {mujoco.mj_id2name(env.mj_model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(9)}
    assert "robot0_link0" in names


@pytest.mark.parametrize(
    ("scenario", "seed"),
    [
        ("panda-middle", 0),
        ("panda-middle", 2),
        ("iiwa-middle", 0),
        ("iiwa-middle", 2),
        ("sawyer-middle", 2),
        ("ur5e-middle", 2),
        ("jaco-middle", 13),
        ("xarm7-middle", 6),
    ],
)
def test_a_random_policy_corrected_never_collides(scenario, seed):
    """Seeds on which the random walk alone hits the block or the table (examples/panda.py:
    on the Panda alone, seeds 0 and 2 collide, closest -0.0006 m; on the IIWA, the Sawyer and
    the 6-joint UR5e, derived from robosuite's MJCF with no hand edits (issue 36), seed 2,
    -0.0078 / -0.0002 / -0.0003 m; the Jaco seed 13, 0.0000 m, the xArm 7 seed 6, -0.0001 m,
    the first such seeds from 0).
    MuJoCo's closest stays at least the buffer, or what the arm's own construction has at the
    start where that is less (the Sawyer's base is 7 mm from its l1 cover whatever it does)."""
    import sys

    from conftest import REPO

    sys.path.insert(0, str(REPO / "examples"))
    try:
        from panda import run  # the example's episode loop
        from random_policy import make
    finally:
        sys.path.pop(0)
    from ikq_sim import SafetyWrapper

    env = SafetyWrapper(ReachGymEnv(load(scenario)))
    env.reset(seed=seed)
    built_in = env.unwrapped.task.min_distance_m()[0]
    collided, closest = run(env, make(env.unwrapped.task.arm.name), seed)
    assert not collided
    assert closest >= min(0.015, built_in) - 1e-9, (closest, built_in)
    assert env.stats.calls > 50


def test_segment_distance_matches_brute_force():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 401)
    for _ in range(50):
        p1, q1, p2, q2 = rng.normal(size=(4, 3))
        if rng.uniform() < 0.2:
            q2 = p2 + 1e-3 * (q1 - p1)  # nearly parallel, nearly a point
        a = p1 + np.outer(t, q1 - p1)
        b = p2 + np.outer(t, q2 - p2)
        brute = np.linalg.norm(a[:, None] - b[None], axis=2).min()
        exact = exporter.segment_distance(p1, q1, p2, q2)
        assert exact <= brute + 1e-12 and brute - exact < 5e-3, (exact, brute)


def test_two_capsules_hold_the_whole_hull_not_only_its_vertices():
    """A rod whose points are all at its two ends, split in the middle: the rod's middle (faces
    that span the cut) lies inside the capsules too; capsules fitted to each end's points alone
    leave it out."""
    rng = np.random.default_rng(1)
    ends = [np.c_[np.full(20, x), rng.uniform(-0.05, 0.05, (20, 2))] for x in (-0.3, 0.3)]
    rod = np.concatenate(ends)
    # points of the rod's middle: halfway between a point of each end (inside the hull)
    middle = 0.5 * (ends[0][rng.integers(20, size=400)] + ends[1][rng.integers(20, size=400)])

    def held(caps, pts):
        inside = np.zeros(len(pts), dtype=bool)
        for a, b, r in caps:
            ab = b - a
            s = np.clip(((pts - a) @ ab) / (ab @ ab), 0, 1) if ab @ ab > 0 else np.zeros(len(pts))
            inside |= np.linalg.norm(pts - a - np.outer(s, ab), axis=1) <= r + 1e-9
        return inside.all()

    vertices_only = [exporter.fit_capsule(e, 0.0) for e in ends]
    assert not held(vertices_only, middle)  # what the split fit did before
    assert held(exporter.fit_two_capsules([rod], axis=0, margin=0.0), middle)


def test_the_in_process_corrector_plans_each_robot_with_its_own_defaults():
    import ikinqp

    from ikq_sim.corrected import LocalCorrector

    client = LocalCorrector(overrides={"buffer_m": 0.02}, robot="panda")
    for robot in ("panda", "kinova3"):
        expected = {**ikinqp.Corrector(robot).params(), "buffer_m": 0.02}
        assert client.params_for(robot) == expected
    assert client.params == client.params_for("panda")
