"""What MuJoCo's distance query does that its callers must know (docs/corrector.md, "Beside
mink"): for a mesh and a box, `mj_geomDistance(mesh, box)` returns `fromto` from the box to the
mesh, not from the first argument to the second. mink reads it the other way round."""

from __future__ import annotations

import mujoco
import numpy as np

XML = """
<mujoco>
  <asset>
    <mesh name="tetra" vertex="0 0 0  0.1 0 0  0 0.1 0  0 0 0.1"/>
  </asset>
  <worldbody>
    <geom name="mesh" type="mesh" mesh="tetra" pos="0 0 0"/>
    <geom name="box" type="box" size="0.05 0.05 0.05" pos="0.3 0 0"/>
  </worldbody>
</mujoco>
"""


def test_fromto_of_a_mesh_and_a_box_starts_on_the_box_whatever_the_argument_order():
    m = mujoco.MjModel.from_xml_string(XML)
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    mesh = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "mesh")
    box = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "box")
    assert m.geom_type[mesh] > m.geom_type[box]
    for g1, g2 in ((mesh, box), (box, mesh)):
        fromto = np.zeros(6)
        dist = mujoco.mj_geomDistance(m, d, g1, g2, 1.0, fromto)
        assert abs(dist - 0.15) < 1e-6  # the mesh's tip at x = 0.1, the box's face at x = 0.25
        assert np.allclose(fromto[:3], [0.25, 0.0, 0.0], atol=1e-6), (g1, g2, fromto)
        assert np.allclose(fromto[3:], [0.1, 0.0, 0.0], atol=1e-6), (g1, g2, fromto)
