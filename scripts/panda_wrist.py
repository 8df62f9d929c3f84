"""Why the Panda's model narrows joint 6 (docs/corrector.md, the robot models): for joint 6
from its MuJoCo limit upwards, the closest MuJoCo meshes of link5 and link7 over 60 joint 7
angles, and the closest of their capsules in the corrector's model, at the Panda's start pose
otherwise.

    .venv/bin/python scripts/panda_wrist.py
"""

from __future__ import annotations

import mujoco
import numpy as np
from ikq_sim import task_model
from ikq_sim.env.metrics import geom_distance
from ikq_sim.export import robot_model as exporter
from ikq_sim.robot_geometry import RobotGeometry


def main() -> int:
    arm = task_model.PANDA
    env = exporter.build_env(arm.name)
    m, d = env.mj_model, env.mj_data
    link = {name: i for i, name in enumerate(arm.links)}
    geoms = {
        name: [g for g, li in env.scene_geoms.robot_link.items() if li == link[name]]
        for name in ("link5", "link7")
    }
    geo = RobotGeometry.load(robot=arm.name)
    caps = [c for c in geo.capsules if c.link in ("link5", "link7")]
    fromto = np.zeros(6)
    print("q6 (rad) | meshes, closest over q7 (m) | capsules, closest over q7 (m)")
    for q6 in np.arange(-0.0175, 3.8, 0.1):
        mesh, capsule = np.inf, np.inf
        for q7 in np.linspace(-2.8973, 2.8973, 60):
            q = np.array(arm.initial_q_rad)
            q[5], q[6] = q6, q7
            d.qpos[env.arm_qpos_idx] = q
            mujoco.mj_kinematics(m, d)
            for g1 in geoms["link5"]:
                for g2 in geoms["link7"]:
                    mesh = min(mesh, geom_distance(m, d, g1, g2, 0.2, fromto))
            poses = geo.link_poses(q)
            ends = {}
            for c in caps:
                p, r = poses[c.link]
                a = p + r @ (c.center_p - c.rot[:, 2] * c.length_m / 2)
                b = p + r @ (c.center_p + c.rot[:, 2] * c.length_m / 2)
                ends.setdefault(c.link, []).append((a, b, c.radius_m))
            capsule = min(capsule, exporter.capsule_distance(ends["link5"], ends["link7"]))
        print(f"{q6:8.3f} | {mesh:+.4f} | {capsule:+.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
