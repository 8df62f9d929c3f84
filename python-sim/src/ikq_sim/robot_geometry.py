"""The corrector's robot model in Python: forward kinematics and world-frame collision capsules
from the very URDF `ikq-corrector` plans with (`services/ikinqp/models/<robot>/<robot>_peg.urdf`),
for drawing. numpy only; tested against MuJoCo's body poses
(`python-sim/tests/test_robot_model.py::test_python_geometry_equals_mujoco_body_poses`).
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ikq_sim import arms, task_model

MODELS_DIR = task_model.MODELS_DIR


def model_file(robot: str, suffix: str) -> Path:
    """The shipped model file of `robot` ("kinova3", "panda", ...): `suffix` is ".urdf",
    ".scene.json" or ".visual.npz" (by name alone: the viewer has no robosuite to derive an
    arm with)."""
    if robot not in arms.arm_names():
        raise ValueError(f"robot {robot!r} is not one of {arms.arm_names()}")
    return MODELS_DIR / robot / f"{robot}_peg{suffix}"


def rpy_matrix(rpy) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def quat_z_onto_wxyz(a, b) -> tuple[float, float, float, float]:
    """The shortest rotation (w, x, y, z) that turns the z axis onto the direction a→b (how
    MuJoCo and rerun lay a capsule along its frame's z)."""
    length = math.dist(a, b)
    d = [(bi - ai) / length for ai, bi in zip(a, b, strict=True)]
    w, x, y = 1.0 + d[2], -d[1], d[0]
    norm = math.sqrt(w * w + x * x + y * y)
    if norm < 1e-9:  # a→b along -z: half a turn about x
        return (0.0, 1.0, 0.0, 0.0)
    return (w / norm, x / norm, y / norm, 0.0)


def matrix_to_quat_xyzw(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method)."""
    t = np.trace(r)
    if t > 0:
        s = 2.0 * np.sqrt(t + 1.0)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = [0.0, 0.0, 0.0, (r[k, j] - r[j, k]) / s]
        q[i] = s / 4
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
    q = np.asarray(q)
    return q / np.linalg.norm(q)


@dataclass(frozen=True)
class Joint:
    name: str
    parent: str
    child: str
    origin_p: np.ndarray
    origin_r: np.ndarray
    axis: np.ndarray | None  # None: fixed


@dataclass(frozen=True)
class Capsule:
    link: str
    center_p: np.ndarray  # in the link frame
    rot: np.ndarray  # link frame from capsule frame; the segment runs along the capsule's z
    length_m: float  # the segment, between the centres of the end spheres
    radius_m: float


@dataclass(frozen=True)
class WorldCapsules:
    """Capsules in the world frame, as rerun's `Capsules3D` takes them: each starts at
    `start_m` and runs `length_m` along the z axis of its rotation `quat_xyzw`."""

    links: list[str]
    start_m: np.ndarray
    quat_xyzw: np.ndarray
    length_m: np.ndarray
    radius_m: np.ndarray


class RobotGeometry:
    """Forward kinematics of the serial chain (world → base → 7 joints → eef) and its capsules."""

    def __init__(self, joints: list[Joint], capsules: list[Capsule]):
        self.joints = joints
        self.capsules = capsules
        self.arm_joints = [j for j in joints if j.axis is not None]

    @classmethod
    def load(cls, urdf: Path | None = None, robot: str = task_model.DEFAULT_ARM) -> RobotGeometry:
        """From a URDF file, or the shipped model of `robot`."""
        urdf = urdf or model_file(robot, ".urdf")
        root = ET.parse(urdf).getroot()

        def origin(el) -> tuple[np.ndarray, np.ndarray]:
            o = el.find("origin")
            xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
            rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
            return np.asarray(xyz), rpy_matrix(rpy)

        joints = []
        for j in root.findall("joint"):
            p, r = origin(j)
            axis = None
            if j.get("type") != "fixed":
                axis = np.asarray([float(v) for v in j.find("axis").get("xyz").split()])
                axis = axis / np.linalg.norm(axis)
            joints.append(
                Joint(
                    j.get("name"),
                    j.find("parent").get("link"),
                    j.find("child").get("link"),
                    p,
                    r,
                    axis,
                )
            )
        # a chain: order the joints from the root
        by_parent = {j.parent: j for j in joints}
        children = {j.child for j in joints}
        link = next(j.parent for j in joints if j.parent not in children)
        chain = []
        while link in by_parent:
            chain.append(by_parent[link])
            link = by_parent[link].child
        if len(chain) != len(joints):
            raise ValueError(f"{urdf}: the joints do not form one chain")
        capsules = []
        for ln in root.findall("link"):
            for c in ln.findall("collision"):
                g = c.find("geometry/capsule")
                if g is None:
                    continue
                p, r = origin(c)
                capsules.append(
                    Capsule(ln.get("name"), p, r, float(g.get("length")), float(g.get("radius")))
                )
        return cls(chain, capsules)

    def link_poses(self, q_rad) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World pose (position, rotation) of every link at joint positions `q_rad` (one per
        joint)."""
        q = np.asarray(q_rad, dtype=float)
        if q.shape != (len(self.arm_joints),):
            raise ValueError(f"expected {len(self.arm_joints)} joint positions, got {q.shape}")
        p, r = np.zeros(3), np.eye(3)
        poses = {self.joints[0].parent: (p, r)}
        i = 0
        for j in self.joints:
            p, r = p + r @ j.origin_p, r @ j.origin_r
            if j.axis is not None:
                r = r @ axis_angle_matrix(j.axis, q[i])
                i += 1
            poses[j.child] = (p, r)
        return poses

    def world_capsules(self, q_rad=None, poses=None) -> WorldCapsules:
        """At joint positions `q_rad`, or from `link_poses` already computed."""
        poses = poses if poses is not None else self.link_poses(q_rad)
        starts, quats = [], []
        for c in self.capsules:
            p, r = poses[c.link]
            rot = r @ c.rot
            starts.append(p + r @ c.center_p - rot[:, 2] * (c.length_m / 2))
            quats.append(matrix_to_quat_xyzw(rot))
        return WorldCapsules(
            links=[c.link for c in self.capsules],
            start_m=np.asarray(starts),
            quat_xyzw=np.asarray(quats),
            length_m=np.asarray([c.length_m for c in self.capsules]),
            radius_m=np.asarray([c.radius_m for c in self.capsules]),
        )

    def peg_tip_m(self, q_rad=None, poses=None) -> np.ndarray:
        """The held peg's far tip in the world frame (at `q_rad`, or from `link_poses`)."""
        p, r = (poses if poses is not None else self.link_poses(q_rad))["eef"]
        return p + r @ task_model.peg_tip_local_m()


def load_visual_meshes(
    path: Path | None = None, robot: str = task_model.DEFAULT_ARM
) -> dict[str, dict]:
    """The robot's decimated visual meshes per link (`ikq_sim.export.visual_meshes`):
    {link: {"vertices_m" (N × 3, link frame), "triangles" (M × 3), "colors" (N × 3 uint8)}}."""
    path = path or model_file(robot, ".visual.npz")
    out: dict[str, dict] = {}
    with np.load(path) as f:
        for name in f.files:
            link, key = name.split("/")
            out.setdefault(link, {})[key] = f[name]
    return out


def fixed_environment(
    cell_json: Path | None = None, robot: str = task_model.DEFAULT_ARM
) -> list[dict]:
    """The fixed boxes (table, pedestal) of the robot model's cell file."""
    cell_json = cell_json or model_file(robot, ".cell.json")
    return json.loads(cell_json.read_text())["environment"]
