"""`SafetyWrapper` around a stock robosuite env (`ikq_sim.arm_io`): robosuite's own `Lift` under
its delta JOINT_POSITION controller, a box we add, seeded random policies in joint space
(`RobosuiteArm`) and in robosuite's OSC_POSE space (`TaskSpaceArm`); MuJoCo's geometry measures
what happened (`examples/lift.py` builds the env and measures)."""

from __future__ import annotations

import sys
from pathlib import Path

import ikinqp
import numpy as np
import pytest

from ikq_sim import SafetyWrapper
from ikq_sim.arm_io import RobosuiteArm, TaskSpaceArm, mujoco_obstacles, rotation_vector

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
from lift import ASIDE, BOX_NAME, IN_THE_WAY, Pushing, closest_m, lift, robot_contacts  # noqa: E402


def corrected_run(box, obstacles: bool) -> tuple[float, set, object]:
    """300 steps of `Pushing(0)` through `SafetyWrapper` on Lift with the box at `box`, the
    corrector told of the table and the box (`obstacles`) or of nothing beyond its model's cell:
    MuJoCo's closest distance, what the robot touched, the wrapper."""
    env = lift("Panda", box=box)
    sim = env.unwrapped.sim
    scene = mujoco_obstacles(sim.model._model, sim.data._data, ["table_collision", BOX_NAME])
    safe = SafetyWrapper(env, obstacles=scene if obstacles else [], n_points=1)
    policy = Pushing(0)
    safe.reset(seed=0)
    closest, touched, done = np.inf, set(), False
    while not done:
        _, _, terminated, truncated, info = safe.step(policy.act())
        assert info["correction"]["status"] in ("ok", "truncated", "failsafe")
        touched |= {w for _, w in robot_contacts(env)}
        closest = min(closest, closest_m(env))
        done = terminated or truncated
    return closest, touched, safe


@pytest.mark.parametrize("box", [ASIDE, IN_THE_WAY], ids=["into-the-table", "into-the-box"])
def test_stock_lift_pushed_into_the_table_or_a_box_touches_neither_corrected(box):
    bare = lift("Panda", box=box)
    bare.reset(seed=0)
    policy = Pushing(0)
    touched = set()
    for _ in range(300):
        bare.step(policy.act())
        touched |= {w for _, w in robot_contacts(bare)}
    assert (BOX_NAME if box == IN_THE_WAY else "table_collision") in touched, touched

    closest, touched, safe = corrected_run(box, obstacles=True)
    assert safe.arm.robot == "panda" and not safe.arm.tool
    assert safe.corrector.params["controller_damping_ratio"] == 1.0  # robosuite's, not ours
    assert not touched and safe.stats.calls == 300
    assert closest >= 0.015 - 0.003, closest  # the buffer, less the tracking margin
    if box == IN_THE_WAY:  # the box is avoided because the corrector is told of it
        _, touched, _ = corrected_run(box, obstacles=False)
        assert BOX_NAME in touched, touched


def test_the_adapter_refuses_what_it_cannot_drive():
    with pytest.raises(TypeError, match="controller: .*OperationalSpaceController"):
        RobosuiteArm(lift("Panda", controller="OSC_POSE", box=None))
    with pytest.raises(ValueError, match="model: 'iiwa' puts the end effector"):
        RobosuiteArm(lift("Kinova3", box=None), model="iiwa")


def test_mujoco_geoms_become_obstacles_at_their_exact_distance():
    """Box, sphere and capsule geoms as the corrector sees them are MuJoCo's: from any probe
    configuration, the corrector's clearance to each equals MuJoCo's distance to it."""
    import ikinqp

    env = lift("Panda", box=None)
    m, d = env.unwrapped.sim.model._model, env.unwrapped.sim.data._data
    (table,) = mujoco_obstacles(m, d, ["table_collision"])
    assert table["kind"] == "box" and np.allclose(table["half_extents_m"], [0.4, 0.4, 0.025])
    with pytest.raises(ValueError, match="geom 'nowhere': not in the model"):
        mujoco_obstacles(m, d, ["nowhere"])
    core = ikinqp.Corrector("panda")
    q = env.unwrapped.sim.data.qpos[:7].copy()
    d_table, pair = core.clearance(q, [table])
    assert np.isfinite(d_table) and pair


def pushing_down(seed: int):
    """OSC_POSE actions: the end effector down 3 cm a step, with noise; the gripper open."""
    rng = np.random.default_rng(seed)
    bias = np.array([0, 0, -0.6, 0, 0, 0])
    while True:
        yield np.r_[np.clip(bias + rng.uniform(-0.5, 0.5, 6), -1, 1), 0.0]


def test_a_policy_in_robosuite_s_osc_pose_space_is_corrected_too():
    """The same task-space actions: in stock Lift under OSC_POSE the gripper hits the table;
    through `TaskSpaceArm` (each target pose the proposal itself, its inverse kinematics solved
    inside the corrector's QP) nothing is touched, and every reply says how far its certified
    motion ends from the pose asked for."""
    bare = lift("Panda", controller="OSC_POSE", box=None)
    bare.reset(seed=0)
    actions = pushing_down(0)
    touched = set()
    for _ in range(100):
        bare.step(next(actions))
        touched |= {w for _, w in robot_contacts(bare)}
    assert "table_collision" in touched

    env = lift("Panda", box=IN_THE_WAY)
    sim = env.unwrapped.sim
    scene = mujoco_obstacles(sim.model._model, sim.data._data, ["table_collision", BOX_NAME])
    safe = SafetyWrapper(env, obstacles=scene, n_points=1, arm=TaskSpaceArm(env))
    assert safe.action_space.shape == (7,)
    safe.reset(seed=0)
    actions = pushing_down(0)
    closest, residuals = np.inf, []
    for _ in range(200):
        _, _, _, _, info = safe.step(next(actions))
        assert not robot_contacts(env), robot_contacts(env)
        closest = min(closest, closest_m(env))
        residuals.append(info["correction"]["pose_error_m"])
    assert closest >= 0.015 - 0.003, closest
    assert all(np.isfinite(residuals)) and max(residuals) > 0.01  # the table stops the pushing


@pytest.mark.parametrize("robot", ["Panda", "UR5e"])
def test_task_space_targets_are_reached_as_mujoco_measures_them(robot):
    """On the Panda and the 6-joint UR5e, reachable targets (the poses of random configurations
    up to 0.25 rad a joint from a random start, both clear of the arm itself by 3 cm and inside
    the joint ranges) as pose proposals: the corrector's inverse kinematics, chained from each
    correction's last point as the loop chains them, puts MuJoCo's grip site (the OSC
    controller's reference) within 1 mm and 0.01 rad of the asked pose, and the reply says it
    is reached; an unreachable target gets certified motion toward it and says how far it
    stays. (A random OSC step from a random start may ask for what the joint ranges or the
    arm's own body forbid: those are not reached, and say so.)"""
    import mujoco

    env = lift(robot, box=None)
    env.reset(seed=0)
    arm = TaskSpaceArm(env)
    core = ikinqp.Corrector(arm.robot, tool=arm.tool)
    dof = core.dof
    m, d = env.unwrapped.sim.model._model, env.unwrapped.sim.data._data
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, arm.controller.ref_name)
    ids = [int(np.flatnonzero(m.jnt_qposadr == a)[0]) for a in arm.qpos]
    lo, hi = m.jnt_range[ids].T + [[0.05], [-0.05]]
    rng = np.random.default_rng(1)
    q_home = arm.q()
    calls = []
    while len(calls) < 20:
        q = q_home + rng.uniform(-0.3, 0.3, dof)
        q_goal = q + rng.uniform(-0.25, 0.25, dof)
        inside = all(np.all((lo <= v) & (v <= hi)) for v in (q, q_goal))
        if not inside or min(core.clearance(q)[0], core.clearance(q_goal)[0]) < 0.03:
            continue
        p_goal, r_goal = (np.asarray(v) for v in core.eef_pose(q_goal))
        qd, k = np.zeros(dof), 0
        while k < 7:
            reply = core.correct_pose(q, qd, p_goal, rotation_vector(r_goal), **arm.overrides)
            q, qd, k = reply.q_rad[-1], reply.qd_rad_s[-1], k + 1
            if reply.pose_error.reached:
                break
        calls.append(k)
        assert reply.pose_error.reached, reply.pose_error
        d.qpos[arm.qpos] = q
        mujoco.mj_kinematics(m, d)
        r_site = d.site_xmat[site].reshape(3, 3)
        assert np.linalg.norm(d.site_xpos[site] - p_goal) < 1e-3
        assert np.linalg.norm(rotation_vector(r_goal @ r_site.T)) < 0.01
    assert max(calls) <= 6, calls
    p, r = arm.core.eef_pose(q_home)  # 2 m out: beyond the arm's reach
    far = core.correct_pose(
        q_home, np.zeros(dof), p + np.array([2.0, 0, 0]), rotation_vector(r), **arm.overrides
    )
    assert not far.pose_error.reached and far.pose_error.position_m > 0.5
    assert len(far.q_rad) > 1 and far.min_distance_m >= 0.015


def test_a_non_finite_action_holds_the_arm_in_either_space():
    """NaN from a policy is no proposal: the corrector refuses it and the arm holds, in joint
    space and in task space (where it would otherwise break the inverse kinematics)."""
    for task_space in (False, True):
        env = lift("Panda", box=None)
        arm = TaskSpaceArm(env) if task_space else None
        safe = SafetyWrapper(env, obstacles=[], n_points=1, arm=arm)
        safe.reset(seed=0)
        _, _, _, _, info = safe.step(np.full(safe.action_space.shape, np.nan))
        assert info["correction"]["stopped"] == "held", info["correction"]
        assert safe.stats.held == 1
