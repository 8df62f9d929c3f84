"""SAFE-6: the corrector's robot models (each shipped arm: the Kinova Gen3 and the Panda)
match the simulator they were exported from.

- Rust forward kinematics (`ikq-corrector fk`) equals MuJoCo's body poses to 1e-9.
- The Python twin of that model (`ikq_sim.robot_geometry`, which the rerun bridge draws with)
  equals them too, and so does its peg tip.
- Every exported capsule encloses its link's MuJoCo collision geometry: at 1000 random
  configurations, against a random probe box near each link, the capsule distance never
  exceeds MuJoCo's mesh distance (both via mj_geomDistance).
- The committed model files are what the exporter writes today.
"""

from __future__ import annotations

import json
import re
import subprocess

import mujoco
import numpy as np
import pytest

from ikq_sim import arms, task_model
from ikq_sim.env.metrics import geom_distance
from ikq_sim.env.reach_env import ReachPegEnv
from ikq_sim.env.scenario import parse
from ikq_sim.export import robot_model as exporter
from ikq_sim.robot_geometry import RobotGeometry, model_file


@pytest.fixture(scope="module", params=arms.arm_names())
def arm(request) -> task_model.Arm:
    return arms.arm(request.param)


@pytest.fixture(scope="module")
def env(arm):
    doc = {
        "name": "probe",
        "robot": arm.name,
        "target": {"center_m": [-0.225, 0.2, 0.825], "half_extents_m": [0.03, 0.03, 0.025]},
        "obstacles": [
            {"id": "probe", "center_m": [0, 0, -5], "half_extents_m": [0.03, 0.04, 0.05]}
        ],
    }
    e = ReachPegEnv(parse(doc), seed=0)
    e.reset()
    return e


def mj_bodies(arm) -> list[str]:
    return [*arm.body_names(), task_model.EEF_BODY]


def random_q(rng, n, env):
    """Uniform over MuJoCo's joint ranges (+-pi for an unlimited joint)."""
    m = env.mj_model
    ids = [m.dof_jntid[i] for i in env.arm_qvel_idx]
    lo = np.array([m.jnt_range[j][0] if m.jnt_limited[j] else -np.pi for j in ids])
    hi = np.array([m.jnt_range[j][1] if m.jnt_limited[j] else np.pi for j in ids])
    return rng.uniform(lo, hi, size=(n, len(ids)))


def test_fk_equals_mujoco_body_poses(arm, env, corrector_bin):
    m, d = env.mj_model, env.mj_data
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in mj_bodies(arm)]
    worst_p = worst_q = 0.0
    for q in random_q(np.random.default_rng(1), 200, env):
        out = subprocess.run(
            [corrector_bin, "--model", arm.name, "fk", "--q-rad", ",".join(repr(x) for x in q)],
            capture_output=True,
            text=True,
            check=True,
        )
        links = json.loads(out.stdout)["links"]
        assert [link["name"] for link in links] == list(arm.links)
        d.qpos[env.arm_qpos_idx] = q
        mujoco.mj_kinematics(m, d)
        for link, bid in zip(links, ids, strict=True):
            worst_p = max(worst_p, np.abs(np.array(link["position_m"]) - d.xpos[bid]).max())
            qa, qb = np.array(link["quat_wxyz"]), d.xquat[bid]
            worst_q = max(worst_q, min(np.abs(qa - qb).max(), np.abs(qa + qb).max()))
    # Measured: 2e-15 m for every arm (the UR5e's wrist was 3e-8 m off while pitch was written
    # from asin, `quat_to_rpy`).
    assert worst_p < 1e-9, worst_p
    assert worst_q < 1e-9, worst_q


PROBE_XML = """<mujoco><worldbody>
<body name="cap" mocap="true"><geom name="cap" type="capsule" size="0.05 0.1"/></body>
<body name="box" mocap="true"><geom name="box" type="box" size="0.03 0.04 0.05"/></body>
<body name="ball" mocap="true"><geom name="ball" type="sphere" size="0.05"/></body>
</worldbody></mujoco>"""


def test_python_geometry_equals_mujoco_body_poses(arm, env):
    m, d = env.mj_model, env.mj_data
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in mj_bodies(arm)]
    geo = RobotGeometry.load(robot=arm.name)
    worst = 0.0
    for q in random_q(np.random.default_rng(3), 100, env):
        d.qpos[env.arm_qpos_idx] = q
        mujoco.mj_kinematics(m, d)
        poses = geo.link_poses(q)
        for name, bid in zip(arm.links, ids, strict=True):
            p, r = poses[name]
            worst = max(worst, np.abs(p - d.xpos[bid]).max())
            worst = max(worst, np.abs(r - d.xmat[bid].reshape(3, 3)).max())
        worst = max(worst, np.abs(geo.peg_tip_m(q) - env.peg_tip_m()).max())
        caps = geo.world_capsules(q)
        for i, c in enumerate(geo.capsules):
            p, r = poses[c.link]
            end = p + r @ (c.center_p + c.rot[:, 2] * c.length_m / 2)
            z = mujoco_rotate_z(caps.quat_xyzw[i])
            worst = max(worst, np.abs(caps.start_m[i] + z * caps.length_m[i] - end).max())
    assert worst < 1e-6, worst


def mujoco_rotate_z(quat_xyzw):
    """The z axis of a rotation given as (x, y, z, w), rotated by MuJoCo (an independent check)."""
    out = np.zeros(3)
    x, y, z, w = quat_xyzw
    mujoco.mju_rotVecQuat(out, np.array([0.0, 0.0, 1.0]), np.array([w, x, y, z]))
    return out


# Configurations per arm at which the capsules are compared with MuJoCo's geometry (issue 36:
# at least 1000), one random probe box near each link at each.
CONFIGURATIONS = 1000


def test_capsules_enclose_mujoco_collision_geometry(arm, env):
    m, d = env.mj_model, env.mj_data
    pm = mujoco.MjModel.from_xml_string(PROBE_XML)
    pd = mujoco.MjData(pm)
    caps = {}
    for c in RobotGeometry.load(robot=arm.name).capsules:
        caps.setdefault(c.link, []).append(c)
    links = arm.links
    sg = env.scene_geoms
    probe_body = env.obstacle_body_ids[0]
    probe_geom = next(iter(sg.obstacle_geoms[probe_body]))
    rng = np.random.default_rng(2)
    fromto = np.zeros(6)
    compared = 0
    for q in random_q(rng, CONFIGURATIONS, env):
        d.qpos[env.arm_qpos_idx] = q
        mujoco.mj_forward(m, d)
        for li, name in enumerate(links):
            bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, mj_bodies(arm)[li])
            geoms = [g for g, link in sg.robot_link.items() if link == li]
            if not geoms:
                continue  # a link with no geometry has no capsule either (the xArm's link 7)
            centre = np.mean([d.geom_xpos[g] for g in geoms], axis=0)
            for _ in range(1):
                box_pos = centre + rng.normal(size=3) * 0.12
                m.body_pos[probe_body] = box_pos
                mujoco.mj_kinematics(m, d)
                mesh = min(geom_distance(m, d, g, probe_geom, 0.5, fromto) for g in geoms)
                if not 1e-4 < mesh < 0.5:
                    continue  # deep overlaps are unreliable in mj_geomDistance (mujoco #3383)
                pd.mocap_pos[1] = box_pos
                capsule = np.inf
                for c in caps[name]:
                    radius, length = c.radius_m, c.length_m
                    rot = d.xmat[bid].reshape(3, 3) @ c.rot
                    pd.mocap_pos[0] = d.xpos[bid] + d.xmat[bid].reshape(3, 3) @ c.center_p
                    quat = np.zeros(4)
                    mujoco.mju_mat2Quat(quat, rot.reshape(-1))
                    pd.mocap_quat[0] = quat
                    if length < 1e-9:  # a ball (the Sawyer's head, wrist): MuJoCo's sphere
                        # (mj_geomDistance can answer distmax for a zero-length capsule)
                        pd.mocap_pos[2] = pd.mocap_pos[0]
                        pm.geom_size[2, 0] = pm.geom_rbound[2] = radius
                        mujoco.mj_kinematics(pm, pd)
                        at = mujoco.mj_geomDistance(pm, pd, 2, 1, 1.0, fromto)
                    else:
                        pm.geom_size[0, :2] = [radius, length / 2]
                        pm.geom_rbound[0] = radius + length / 2
                        mujoco.mj_kinematics(pm, pd)
                        at = mujoco.mj_geomDistance(pm, pd, 0, 1, 1.0, fromto)
                    capsule = min(capsule, at)
                assert capsule <= mesh + 1e-6, (name, q, box_pos, capsule, mesh)
                compared += 1
    m.body_pos[probe_body] = [0, 0, -5]
    assert compared > 3 * CONFIGURATIONS, compared


def test_gripper_capsules_hold_the_fingers_while_the_arm_swings_them():
    """SAFE-6 for the under-actuated fingers: in every state MuJoCo's dynamics put them in while
    the arm is driven hard back and forth (the fingers swing on their linkage), every vertex of
    the gripper's collision geometry lies inside one of the eef link's capsules. These states
    are not the ones the exporter fitted to (it moves the fingers with the arm frozen)."""
    from ikq_sim.env.gym_env import ReachGymEnv
    from ikq_sim.env.scenario import load

    gym_env = ReachGymEnv(load("train"))
    gym_env.reset(seed=5)
    task = gym_env.task
    m, d = task.mj_model, task.mj_data
    eef = [c for c in RobotGeometry.load().capsules if c.link == "eef"]
    segments = [
        (
            c.center_p - c.rot[:, 2] * c.length_m / 2,
            c.center_p + c.rot[:, 2] * c.length_m / 2,
            c.radius_m,
        )
        for c in eef
    ]
    sg = task.scene_geoms
    geoms = [g for g, link in sg.robot_link.items() if link == len(task.arm.bodies)]
    geoms = [g for g in geoms if g != task.peg_geom_id]
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, task_model.EEF_BODY)
    rng = np.random.default_rng(4)
    worst, spread = -np.inf, []
    for step in range(80):
        push = np.r_[np.sign(np.sin(step / 4 + np.arange(7))) * rng.uniform(0.5, 1, 7), 1.0]
        gym_env.step(push)
        spread.append(d.qpos[task.gripper_qpos_idx].copy())
        rot, pos = d.xmat[bid].reshape(3, 3), d.xpos[bid]
        pts = np.concatenate([(exporter.geom_points_world(m, d, g) - pos) @ rot for g in geoms])
        inside = np.full(len(pts), np.inf)
        for a, b, r in segments:
            ab = b - a
            t = np.clip(((pts - a) @ ab) / (ab @ ab), 0, 1)
            inside = np.minimum(inside, np.linalg.norm(pts - a - np.outer(t, ab), axis=1) - r)
        worst = max(worst, float(inside.max()))
    assert np.ptp(np.asarray(spread), axis=0).max() > 0.01  # the fingers did move
    # Measured: the outermost vertex 1.3 mm inside, finger joints spread over 0.031 rad (the
    # capsules fitted without the open fingers held these states as well).
    assert worst <= 1e-9, worst


NUMBER = re.compile(r"-?\d+\.?\d*(?:[eE][-+]?\d+)?")


def test_committed_model_is_not_stale(arm, tmp_path):
    """Same text and numbers as a fresh export; numbers may differ in the last digits (numpy and
    BLAS builds round differently), not by more than 1e-12."""
    exporter.export(tmp_path, arm.name)
    for f in (
        model_file(arm.name, suffix) for suffix in (".urdf", ".srdf", ".scene.json", ".cell.json")
    ):
        fresh, committed = (tmp_path / f.name).read_text(), f.read_text()
        stale = (
            f"{f.name} is stale: regenerate with `ikq-export-model --robosuite {arm.robot} "
            f"--out services/ikinqp/models/{arm.name}`"
        )
        assert NUMBER.sub("#", fresh) == NUMBER.sub("#", committed), stale
        a = np.array([float(x) for x in NUMBER.findall(fresh)])
        b = np.array([float(x) for x in NUMBER.findall(committed)])
        assert a.shape == b.shape and np.allclose(a, b, rtol=1e-12, atol=1e-12), stale


def test_visual_meshes_lie_on_mujoco_s_visual_geometry(arm, env):
    """The drawing meshes (`<robot>_peg.visual.npz`), put where the Python FK says each link is,
    match MuJoCo's own visual meshes at random configurations: every drawn vertex is within a
    clustering cell's diagonal of a MuJoCo vertex and every MuJoCo vertex within one of a drawn
    vertex (a mesh in the wrong link's frame would be off by centimetres)."""
    from scipy.spatial import cKDTree

    from ikq_sim.export.visual_meshes import CELL_M, link_of_geoms
    from ikq_sim.robot_geometry import load_visual_meshes

    m, d = env.mj_model, env.mj_data
    geo = RobotGeometry.load(robot=arm.name)
    meshes = load_visual_meshes(robot=arm.name)
    owner = link_of_geoms(m, arm.body_names(), list(arm.links))
    assert set(meshes) == set(owner.values()) <= set(arm.links)
    # a link without a drawn mesh has no geometry in MuJoCo at all (the Jaco's link 7)
    for li, link in enumerate(arm.links):
        if link not in meshes:
            assert not [g for g, i in env.scene_geoms.robot_link.items() if i == li], link
    d.qpos[env.gripper_qpos_idx] = env.closed_gripper_qpos
    worst = 0.0
    for q in random_q(np.random.default_rng(5), 5, env):
        d.qpos[env.arm_qpos_idx] = q
        mujoco.mj_kinematics(m, d)
        poses = geo.link_poses(q)
        for link, mesh in meshes.items():
            p, r = poses[link]
            drawn = p + mesh["vertices_m"].astype(float) @ r.T
            assert mesh["triangles"].max() < len(drawn) and len(mesh["colors"]) == len(drawn)
            truth = []
            for g in (g for g, ln in owner.items() if ln == link):
                mid = m.geom_dataid[g]
                v = m.mesh_vert[m.mesh_vertadr[mid] : m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
                truth.append(d.geom_xpos[g] + v @ d.geom_xmat[g].reshape(3, 3).T)
            truth = np.concatenate(truth)
            worst = max(worst, cKDTree(truth).query(drawn)[0].max())
            worst = max(worst, cKDTree(drawn).query(truth)[0].max())
    assert worst <= CELL_M * 3**0.5 + 1e-6, worst
