"""The robot's visual meshes, for drawing it as the robot a user recognises (the rerun bridge):
MuJoCo's visual geoms of the compiled task model (arm links, and the gripper held closed on
the peg), decimated by vertex clustering and put into the frames of the corrector's URDF links,
one mesh per link.

Written by `ikq-export-model` beside the URDF as `<robot>_peg.visual.npz`: for every link
`<link>/vertices_m` (float32, N × 3, in the link frame), `<link>/triangles` (uint32, M × 3) and
`<link>/colors` (uint8, N × 3, MuJoCo's geom colours). Drawing only: the corrector never reads
it (its shapes are the capsules). Clustering moves every vertex by less than a cell's diagonal:
`python-sim/tests/test_robot_model.py` checks that bound against MuJoCo's own visual meshes at
random configurations.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from ikq_sim import task_model

# Vertex clustering cell: the vertices of a mesh within one cell merge into their mean, so no
# vertex moves more than the cell's diagonal (8.7 mm). 34 000 triangles for arm and gripper
# instead of 103 000.
CELL_M = 0.005


def cluster(vertices: np.ndarray, triangles: np.ndarray, cell_m: float):
    """Vertex clustering: each cell's vertices become their mean; triangles that collapse or
    repeat are dropped. Deterministic (integer cells, sorted)."""
    cells = np.floor(vertices / cell_m).astype(np.int64)
    _, inverse = np.unique(cells, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((inverse.max() + 1, 3))
    np.add.at(sums, inverse, vertices)
    merged = sums / np.bincount(inverse)[:, None]
    t = inverse[triangles]
    t = t[(t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2])]
    _, first = np.unique(np.sort(t, axis=1), axis=0, return_index=True)
    return merged, t[np.sort(first)]


def _body_pose(m, d, body: int) -> tuple[np.ndarray, np.ndarray]:
    return d.xpos[body].copy(), d.xmat[body].reshape(3, 3).copy()


VISUAL_GROUP = 1  # robosuite's group of the robot's visual geoms


def _is_visual(m, g: int) -> bool:
    """A mesh that is drawn: robosuite's visual group, or one that collides with nothing (an
    arm whose visual meshes also collide, as the xArm 7's, has no other)."""
    return m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH and (
        m.geom_group[g] == VISUAL_GROUP or (m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0)
    )


def _rgb(m, g: int) -> np.ndarray:
    mat = m.geom_matid[g]
    rgba = m.mat_rgba[mat] if mat >= 0 else m.geom_rgba[g]
    return np.round(255 * np.clip(rgba[:3], 0, 1)).astype(np.uint8)


def link_of_geoms(m, arm_bodies: list[str], links: list[str]) -> dict[int, str]:
    """Each visual mesh geom of the robot and the URDF link whose frame it moves with: the arm
    body it hangs from, or `links[-1]` (the eef) for the gripper's."""
    body_ids = {
        mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b): i for i, b in enumerate(arm_bodies)
    }
    out = {}
    for g in range(m.ngeom):
        if not _is_visual(m, g):
            continue
        b = int(m.geom_bodyid[g])
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        if name.startswith(task_model.GRIPPER_PREFIX):
            out[g] = links[-1]
            continue
        while b > 0 and b not in body_ids:
            b = int(m.body_parentid[b])
        if b in body_ids:
            out[g] = links[body_ids[b]]
    return out


def visual_meshes(env, arm_bodies: list[str], links: list[str], q_rad) -> dict[str, dict]:
    """Per link: decimated vertices in the link frame, triangles and vertex colours, at `q_rad`
    (the scenario's start) with the gripper closed on the peg."""
    m, d = env.mj_model, env.mj_data
    d.qpos[env.arm_qpos_idx] = np.asarray(q_rad)
    d.qpos[env.gripper_qpos_idx] = env.closed_gripper_qpos
    mujoco.mj_forward(m, d)
    frames = {
        links[i]: _body_pose(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b))
        for i, b in enumerate(arm_bodies)
    }
    frames[links[-1]] = _body_pose(
        m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, task_model.EEF_BODY)
    )
    parts: dict[str, list] = {}
    for g, link in sorted(link_of_geoms(m, arm_bodies, links).items()):
        mid = m.geom_dataid[g]
        va, vn = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
        fa, fn = m.mesh_faceadr[mid], m.mesh_facenum[mid]
        vertices, triangles = cluster(
            m.mesh_vert[va : va + vn].astype(np.float64),
            m.mesh_face[fa : fa + fn].astype(np.int64),
            CELL_M,
        )
        world = d.geom_xpos[g] + vertices @ d.geom_xmat[g].reshape(3, 3).T
        p, r = frames[link]
        local = (world - p) @ r
        parts.setdefault(link, []).append((local, triangles, _rgb(m, g)))
    out = {}
    for link, meshes in parts.items():
        offsets = np.cumsum([0] + [len(v) for v, _, _ in meshes[:-1]])
        out[link] = {
            "vertices_m": np.concatenate([v for v, _, _ in meshes]).astype(np.float32),
            "triangles": np.concatenate(
                [t + o for (_, t, _), o in zip(meshes, offsets, strict=True)]
            ).astype(np.uint32),
            "colors": np.concatenate([np.tile(c, (len(v), 1)) for v, _, c in meshes]),
        }
    return out


def write(path: Path, meshes: dict[str, dict]) -> None:
    """The file `ikq_sim.robot_geometry.load_visual_meshes` reads."""
    np.savez_compressed(
        path, **{f"{link}/{key}": a for link, arrays in meshes.items() for key, a in arrays.items()}
    )
