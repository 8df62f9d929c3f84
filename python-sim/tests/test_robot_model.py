"""SAFE-6: the corrector's robot model matches the simulator it was exported from.

- Rust forward kinematics (`ikq-corrector fk`) equals MuJoCo's body poses to 1e-6.
- Every exported capsule encloses its link's MuJoCo collision geometry: against random probe
  boxes, the capsule distance never exceeds MuJoCo's mesh distance (both via mj_geomDistance).
- The committed model files are what the exporter writes today.
"""

from __future__ import annotations

import json
import re
import subprocess
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from ikq_sim import task_model
from ikq_sim.env.metrics import geom_distance
from ikq_sim.env.reach_env import ReachPegEnv
from ikq_sim.env.scenario import parse
from ikq_sim.export import robot_model as exporter

URDF = exporter.DEFAULT_OUT / f"{exporter.MODEL_NAME}.urdf"
SCENE = exporter.DEFAULT_OUT / f"{exporter.MODEL_NAME}.scene.json"
MJ_BODIES = [task_model.ROBOT_PREFIX + b for b in task_model.ARM_BODIES] + [task_model.EEF_BODY]


@pytest.fixture(scope="module")
def env():
    doc = {
        "name": "probe",
        "target": {"center_m": [-0.225, 0.2, 0.825], "half_extents_m": [0.03, 0.03, 0.025]},
        "obstacles": [
            {"id": "probe", "center_m": [0, 0, -5], "half_extents_m": [0.03, 0.04, 0.05]}
        ],
    }
    e = ReachPegEnv(parse(doc), seed=0)
    e.reset()
    return e


def random_q(rng, n):
    lo = np.array([-np.pi, -2.41, -np.pi, -2.66, -np.pi, -2.23, -np.pi])
    return rng.uniform(lo, -lo, size=(n, 7))


def test_fk_equals_mujoco_body_poses(env, corrector_bin):
    m, d = env.sim.model._model, env.sim.data._data
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in MJ_BODIES]
    worst_p = worst_q = 0.0
    for q in random_q(np.random.default_rng(1), 200):
        out = subprocess.run(
            [corrector_bin, "fk", "--q-rad", ",".join(repr(x) for x in q)],
            capture_output=True,
            text=True,
            check=True,
        )
        links = json.loads(out.stdout)["links"]
        assert [link["name"] for link in links][0] == "base" and len(links) == len(ids)
        d.qpos[env.arm_qpos_idx] = q
        mujoco.mj_kinematics(m, d)
        for link, bid in zip(links, ids, strict=True):
            worst_p = max(worst_p, np.abs(np.array(link["position_m"]) - d.xpos[bid]).max())
            qa, qb = np.array(link["quat_wxyz"]), d.xquat[bid]
            worst_q = max(worst_q, min(np.abs(qa - qb).max(), np.abs(qa + qb).max()))
    assert worst_p < 1e-6, worst_p
    assert worst_q < 1e-6, worst_q


def urdf_capsules():
    """{link name: [(origin xyz, rpy, radius, length)]} from the committed URDF."""
    caps = {}
    for link in ET.parse(URDF).getroot().iter("link"):
        for col in link.iter("collision"):
            o = col.find("origin")
            c = col.find("geometry/capsule")
            caps.setdefault(link.get("name"), []).append(
                (
                    np.array(o.get("xyz").split(), float),
                    np.array(o.get("rpy").split(), float),
                    float(c.get("radius")),
                    float(c.get("length")),
                )
            )
    return caps


def rpy_matrix(rpy):
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


PROBE_XML = """<mujoco><worldbody>
<body name="cap" mocap="true"><geom name="cap" type="capsule" size="0.05 0.1"/></body>
<body name="box" mocap="true"><geom name="box" type="box" size="0.03 0.04 0.05"/></body>
</worldbody></mujoco>"""


def test_capsules_enclose_mujoco_collision_geometry(env):
    m, d = env.sim.model._model, env.sim.data._data
    pm = mujoco.MjModel.from_xml_string(PROBE_XML)
    pd = mujoco.MjData(pm)
    caps = urdf_capsules()
    links = exporter.LINKS
    sg = env.scene_geoms
    probe_body = env.obstacle_body_ids[0]
    probe_geom = next(iter(sg.obstacle_geoms[probe_body]))
    rng = np.random.default_rng(2)
    fromto = np.zeros(6)
    compared = 0
    for q in random_q(rng, 25):
        d.qpos[env.arm_qpos_idx] = q
        mujoco.mj_forward(m, d)
        for li, name in enumerate(links):
            bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, MJ_BODIES[li])
            geoms = [g for g, link in sg.robot_link.items() if link == li]
            centre = np.mean([d.geom_xpos[g] for g in geoms], axis=0)
            for _ in range(6):
                box_pos = centre + rng.normal(size=3) * 0.12
                m.body_pos[probe_body] = box_pos
                mujoco.mj_kinematics(m, d)
                mesh = min(geom_distance(m, d, g, probe_geom, 0.5, fromto) for g in geoms)
                if not 1e-4 < mesh < 0.5:
                    continue  # deep overlaps are unreliable in mj_geomDistance (mujoco #3383)
                pd.mocap_pos[1] = box_pos
                capsule = np.inf
                for xyz, rpy, radius, length in caps[name]:
                    rot = d.xmat[bid].reshape(3, 3) @ rpy_matrix(rpy)
                    pd.mocap_pos[0] = d.xpos[bid] + d.xmat[bid].reshape(3, 3) @ xyz
                    quat = np.zeros(4)
                    mujoco.mju_mat2Quat(quat, rot.reshape(-1))
                    pd.mocap_quat[0] = quat
                    pm.geom_size[0, :2] = [radius, length / 2]
                    pm.geom_rbound[0] = radius + length / 2
                    mujoco.mj_kinematics(pm, pd)
                    capsule = min(capsule, mujoco.mj_geomDistance(pm, pd, 0, 1, 1.0, fromto))
                assert capsule <= mesh + 1e-6, (name, q, box_pos, capsule, mesh)
                compared += 1
    m.body_pos[probe_body] = [0, 0, -5]
    assert compared > 300, compared


NUMBER = re.compile(r"-?\d+\.?\d*(?:[eE][-+]?\d+)?")


def test_committed_model_is_not_stale(tmp_path):
    """Same text and numbers as a fresh export; numbers may differ in the last digits (numpy and
    BLAS builds round differently), not by more than 1e-12."""
    exporter.export(tmp_path)
    for f in (URDF, SCENE):
        fresh, committed = (tmp_path / f.name).read_text(), f.read_text()
        stale = f"{f.name} is stale: regenerate with `ikq-export-model`"
        assert NUMBER.sub("#", fresh) == NUMBER.sub("#", committed), stale
        a = np.array([float(x) for x in NUMBER.findall(fresh)])
        b = np.array([float(x) for x in NUMBER.findall(committed)])
        assert a.shape == b.shape and np.allclose(a, b, rtol=1e-12, atol=1e-12), stale
