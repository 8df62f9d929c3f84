"""The corrector's model of any serial arm from its own file: `ikq-export-model --mjcf FILE` or
`--urdf FILE`, with `--base BODY --tip BODY` naming the chain (MJCF bodies, URDF links).

MuJoCo compiles the file (a URDF through its own URDF parser, its `package://` meshes found in
the file's ancestor directories, visual meshes left out), and the model is read from what it
compiled, as for robosuite's arms (`robot_model`):

- the chain: every body from `--base` down to `--tip`; one with a hinge joint starts a link
  (its frame at the joint's anchor), one without a joint is fixed to the link above it; a slide,
  ball or free joint, or two joints in one body, is refused naming it;
- the links' collision geometry (geoms that collide with something: meshes, boxes, cylinders,
  spheres, capsules, ellipsoids) in enclosing capsules, several per link where the geometry
  says so (`robot_model.tightest`); the bodies below the tip (a gripper) are the `eef` link's,
  over their joints' ranges;
- the cell: every other collision geom welded to the world, as the box that encloses it (a
  plane as a slab under its surface), in `<name>.cell.json`;
- the allowed-collision matrix sampled on MuJoCo's geometry (adjacent, never close, never
  touching though the capsules are too coarse, always in contact), as for robosuite's arms;
- the start pose (`--home`, else the file's keyframe `home`, else its default pose) and the
  failsafe presets (`--failsafe`: one pose or three, default the start), each checked in the
  written model: a pose inside the buffer is refused naming the pair and the distance.
- a held tool (`--tool`, `Tool`): a capsule in the tip's frame, added to MuJoCo's model below
  the tip (sampled with the eef) and the eef's last capsule, named "tool".

Joint speed limits come from the URDF's `<limit velocity>`; an MJCF has none, so
`--velocity-rad-s` is required there. The controller block is robosuite's joint-position
controller's (`task_model.controller_block`); `ikq_sim.arm_io.RobosuiteArm` overrides it from
the env the arm runs in. No visual meshes are written (`.visual.npz`, which only the viewer
reads)."""

from __future__ import annotations

import hashlib
import json
import math
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import mujoco
import numpy as np

from ikq_sim import task_model
from ikq_sim.export import robot_model as rm

HINGE = mujoco.mjtJoint.mjJNT_HINGE
JOINT_KINDS = {
    mujoco.mjtJoint.mjJNT_FREE: "free",
    mujoco.mjtJoint.mjJNT_BALL: "ball",
    mujoco.mjtJoint.mjJNT_SLIDE: "slide",
    mujoco.mjtJoint.mjJNT_HINGE: "hinge",
}
# An infinite plane (size 0) in the cell: a slab this wide (half, m) and this thick under it.
PLANE_HALF_M = 5.0
PLANE_THICKNESS_M = 0.02
# Finger states sampled, besides each joint's range ends and middle, for the eef's capsules.
FINGER_SAMPLES = 24
# The body (and geom) an attached tool (`--tool`) is added to the compiled model as, below the
# tip: MuJoCo samples and measures it with the eef, and its capsule is the eef's last, "tool".
TOOL_BODY = "ikq_tool"
MAX_TOOL_M = 2.0  # a tool's end points within this of the tip, its radius at most MAX_TOOL_M / 4


@dataclass(frozen=True)
class Tool:
    """A held tool: the capsule from `a_m` to `b_m` with `radius_m`, in the --tip body's frame
    (a ball where the two ends meet)."""

    a_m: tuple[float, float, float]
    b_m: tuple[float, float, float]
    radius_m: float

    @classmethod
    def parse(cls, text: str) -> Tool:
        """`--tool AX,AY,AZ,BX,BY,BZ,R` (m), or a ValueError naming the flag."""
        try:
            v = [float(x) for x in text.split(",")]
        except ValueError:
            raise ValueError(
                f"--tool: seven numbers AX,AY,AZ,BX,BY,BZ,R (m), got {text!r}"
            ) from None
        if len(v) != 7 or not all(math.isfinite(x) for x in v):
            raise ValueError(f"--tool: seven finite numbers AX,AY,AZ,BX,BY,BZ,R (m), got {text!r}")
        if max(abs(x) for x in v[:6]) > MAX_TOOL_M or not 0 < v[6] <= MAX_TOOL_M / 4:
            raise ValueError(
                f"--tool: ends within {MAX_TOOL_M} m of the tip, radius in (0, {MAX_TOOL_M / 4}] m"
            )
        return cls(tuple(v[:3]), tuple(v[3:6]), v[6])

    def json(self) -> dict:
        return {
            "body": TOOL_BODY,
            "a_m": list(self.a_m),
            "b_m": list(self.b_m),
            "radius_m": self.radius_m,
        }


def spec_of(path: Path, urdf: bool) -> tuple[mujoco.MjSpec, dict[str, float]]:
    """The file as a MuJoCo spec to add to (a URDF through `urdf_for_mujoco`), and the URDF's
    joint speed limits by joint name (none for an MJCF)."""
    if urdf:
        text, speeds = urdf_for_mujoco(path)
        return mujoco.MjSpec.from_string(text), speeds
    spec = mujoco.MjSpec.from_file(str(path))
    spec.meshdir = str(path.parent / spec.meshdir) if spec.meshdir else str(path.parent)
    spec.texturedir = str(path.parent)
    return spec, {}


def add_tool(spec: mujoco.MjSpec, tip: str, tool: Tool) -> None:
    """`tool` as body and geom TOOL_BODY below body `tip` of `spec`."""
    body = spec.body(tip)
    if body is None:
        raise ValueError(f"--tip: no body {tip!r} in the model")
    held = body.add_body()
    held.name = TOOL_BODY
    g = held.add_geom()
    g.name = TOOL_BODY
    if np.allclose(tool.a_m, tool.b_m):
        g.type, g.pos, g.size = mujoco.mjtGeom.mjGEOM_SPHERE, tool.a_m, [tool.radius_m, 0, 0]
    else:
        g.type, g.fromto = mujoco.mjtGeom.mjGEOM_CAPSULE, [*tool.a_m, *tool.b_m]
        g.size = [tool.radius_m, 0, 0]


@dataclass
class Chain:
    """An arm read from a compiled model: its links (base, one per hinge, "eef"), each link's
    frame body and joint, the bodies whose geoms each link carries, and the joints below the
    tip (a gripper's fingers) with their qpos addresses."""

    m: mujoco.MjModel
    d: mujoco.MjData
    links: list[str]
    joints: list[int]  # MuJoCo joint ids, one per link after the base
    frame_bodies: list[int]  # per link: the body whose frame (at its joint's anchor) it is
    link_of_body: dict[int, int]
    fingers: list[int]  # joint ids below the tip

    @property
    def qpos(self) -> np.ndarray:
        return np.array([self.m.jnt_qposadr[j] for j in self.joints])

    def frame(self, li: int) -> tuple[np.ndarray, np.ndarray]:
        """Link `li`'s frame in the world now: its body's, moved to its joint's anchor."""
        b = self.frame_bodies[li]
        p, r = self.d.xpos[b].copy(), self.d.xmat[b].reshape(3, 3).copy()
        if 0 < li <= len(self.joints):
            p = p + r @ self.m.jnt_pos[self.joints[li - 1]]
        return p, r

    def set_q(self, q) -> None:
        self.d.qpos[self.qpos] = np.asarray(q)
        mujoco.mj_kinematics(self.m, self.d)

    def geoms_of_links(self) -> dict[int, list[int]]:
        out: dict[int, list[int]] = {li: [] for li in range(len(self.links))}
        for g in range(self.m.ngeom):
            li = self.link_of_body.get(int(self.m.geom_bodyid[g]))
            if li is not None and collides(self.m, g):
                out[li].append(g)
        return out


def collides(m, g: int) -> bool:
    return bool(m.geom_contype[g] or m.geom_conaffinity[g])


def name_of(m, kind, i: int) -> str:
    return mujoco.mj_id2name(m, kind, i) or f"#{i}"


def body_id(m, name: str, flag: str) -> int:
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
    if b < 0:
        bodies = [name_of(m, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(1, m.nbody)]
        raise ValueError(f"{flag}: no body {name!r} in the model; its bodies: {', '.join(bodies)}")
    return b


def read_chain(m, base: str, tip: str) -> Chain:
    """The chain from body `base` down to body `tip` (module docs), or a ValueError naming the
    flag, body or joint that does not fit."""
    b0, bt = body_id(m, base, "--base"), body_id(m, tip, "--tip")
    path = [bt]
    while path[-1] != b0:
        if path[-1] == 0:
            raise ValueError(f"--tip: body {tip!r} is not below --base {base!r}")
        path.append(int(m.body_parentid[path[-1]]))
    path.reverse()
    links, joints, frame_bodies = ["base"], [], [b0]
    link_on_path = {b0: 0}
    for b in path[1:]:
        n = int(m.body_jntnum[b])
        body = name_of(m, mujoco.mjtObj.mjOBJ_BODY, b)
        if n > 1:
            raise ValueError(f"body {body!r} has {n} joints; an arm's body has at most one")
        if n == 1:
            j = int(m.body_jntadr[b])
            if m.jnt_type[j] != HINGE:
                raise ValueError(
                    f"joint {name_of(m, mujoco.mjtObj.mjOBJ_JOINT, j)!r} of body {body!r} is "
                    f"not revolute ({JOINT_KINDS[m.jnt_type[j]]})"
                )
            joints.append(j)
            frame_bodies.append(b)
            links.append(body)
        link_on_path[b] = len(links) - 1
    if not joints:
        raise ValueError(f"no hinge joint between --base {base!r} and --tip {tip!r}")
    eef = len(links)
    links.append("eef")
    frame_bodies.append(bt)
    link_of_body, fingers = {}, []
    for b in range(1, m.nbody):  # every body below the base: the link of its nearest path body
        a = b
        while a not in link_on_path and a != 0:
            a = int(m.body_parentid[a])
        if a == 0:
            continue  # not the arm's
        on_path = b in link_on_path
        link_of_body[b] = link_on_path[b] if on_path else eef if a == bt else link_on_path[a]
        if on_path:
            continue
        for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
            joint = name_of(m, mujoco.mjtObj.mjOBJ_JOINT, j)
            body = name_of(m, mujoco.mjtObj.mjOBJ_BODY, b)
            if a != bt:
                raise ValueError(
                    f"joint {joint!r} moves body {body!r}, which hangs off the chain above the "
                    "tip; only bodies below --tip may have joints"
                )
            if m.jnt_type[j] not in (HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                raise ValueError(
                    f"joint {joint!r} of body {body!r} below the tip is a "
                    f"{JOINT_KINDS[m.jnt_type[j]]} joint; a gripper's joints hinge or slide"
                )
            fingers.append(j)
    return Chain(m, mujoco.MjData(m), links, joints, frame_bodies, link_of_body, fingers)


def finger_states(chain: Chain) -> list[np.ndarray]:
    """qpos vectors of the fingers' joints: each range's ends and middle together, and seeded
    random states inside the ranges (independent: at least what any coupling allows)."""
    m = chain.m
    if not chain.fingers:
        return [chain.d.qpos.copy()]
    lo = np.array([m.jnt_range[j][0] if m.jnt_limited[j] else -math.pi for j in chain.fingers])
    hi = np.array([m.jnt_range[j][1] if m.jnt_limited[j] else math.pi for j in chain.fingers])
    rng = np.random.default_rng(rm.ACM_SEED)
    fingers = [lo, hi, 0.5 * (lo + hi), *(rng.uniform(lo, hi) for _ in range(FINGER_SAMPLES))]
    adr = [m.jnt_qposadr[j] for j in chain.fingers]
    states = []
    for f in fingers:
        q = m.qpos0.copy()
        q[adr] = f
        states.append(q)
    return states


def link_capsules(chain: Chain, fine=frozenset(), tool: Tool | None = None) -> dict[str, list]:
    """Per link, capsules (in the link frame) that enclose its collision geometry, the eef's
    over every finger state (`finger_states`); a link with none gets none; the links named in
    `fine` are fitted finer (`robot_model.FINE`). A `tool` (its geom TOOL_BODY) is the eef's
    last capsule, itself grown by the enclosing margin, not fitted with the rest."""
    m, d = chain.m, chain.d
    held = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, TOOL_BODY)
    geoms = {li: [g for g in gs if g != held] for li, gs in chain.geoms_of_links().items()}
    hulls: dict[int, list[np.ndarray]] = {li: [] for li in geoms}
    for state in finger_states(chain):
        d.qpos[:] = state
        mujoco.mj_kinematics(m, d)
        for li, gs in geoms.items():
            if li != len(chain.links) - 1 and hulls[li]:
                continue  # only the eef's geometry moves with the fingers
            p, r = chain.frame(li)
            hulls[li] += [(rm.geom_points_world(m, d, g) - p) @ r for g in gs]
    out = {}
    for li, hs in hulls.items():
        if not hs:
            out[chain.links[li]] = []
            continue
        one = rm.fit_capsule(np.concatenate(hs), rm.ENCLOSE_MARGIN_M)
        out[chain.links[li]] = rm.tightest(hs, one, **(rm.FINE if chain.links[li] in fine else {}))
    if tool is not None:
        a, b = np.array(tool.a_m), np.array(tool.b_m)
        out["eef"].append((a, b, tool.radius_m + rm.ENCLOSE_MARGIN_M))
    d.qpos[:] = m.qpos0
    return out


def cell_boxes(chain: Chain) -> list[dict]:
    """Every collision geom welded to the world and not the arm's, as the box that encloses it
    grown by the enclosing margin (a box as itself; a plane as a slab under its surface)."""
    m, d = chain.m, chain.d
    mujoco.mj_kinematics(m, d)
    boxes = []
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if b in chain.link_of_body or m.body_weldid[b] != 0 or not collides(m, g):
            continue
        rot, pos = d.geom_xmat[g].reshape(3, 3), d.geom_xpos[g].copy()
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            sx, sy = (s if s > 0 else PLANE_HALF_M for s in m.geom_size[g][:2])
            half = np.array([sx, sy, 0.5 * PLANE_THICKNESS_M])
            pos = pos - rot[:, 2] * half[2]
        elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            half = m.geom_size[g].copy()
        else:
            local = (rm.geom_points_world(m, d, g) - pos) @ rot
            lo, hi = local.min(axis=0), local.max(axis=0)
            half, pos = 0.5 * (hi - lo), pos + rot @ (0.5 * (hi + lo))
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, rot.reshape(-1))
        boxes.append(
            {
                "id": name_of(m, mujoco.mjtObj.mjOBJ_GEOM, g).replace("#", "geom"),
                "center_m": pos.tolist(),
                "half_extents_m": (half + rm.ENCLOSE_MARGIN_M).tolist(),
                "quat_wxyz": q.tolist(),
            }
        )
    return boxes


def urdf_joints(chain: Chain, velocity_rad_s: list[float]) -> tuple:
    """The base pose, the joints (origin in the parent link's frame, axis, limits, speed) and
    the eef offset, from MuJoCo's frames at the default pose with every arm joint at zero."""
    m, d = chain.m, chain.d
    d.qpos[:] = m.qpos0
    chain.set_q(np.zeros(len(chain.joints)))
    frames = [chain.frame(li) for li in range(len(chain.links))]
    base_p, base_r = frames[0]
    base_q = np.zeros(4)
    mujoco.mju_mat2Quat(base_q, base_r.reshape(-1))
    joints = []
    for k, j in enumerate(chain.joints):
        xyz, q = rm.relative(*frames[k], *frames[k + 1])
        limited = bool(m.jnt_limited[j])
        wide = task_model.CONTINUOUS_RANGE_RAD
        lo, hi = m.jnt_range[j] if limited else (-wide, wide)
        joints.append(
            {
                "name": name_of(m, mujoco.mjtObj.mjOBJ_JOINT, j),
                "parent": chain.links[k],
                "child": chain.links[k + 1],
                "xyz": xyz,
                "rpy": rm.quat_to_rpy(q),
                "axis": m.jnt_axis[j],
                "lower": float(lo),
                "upper": float(hi),
                "limited": limited,
                "velocity": velocity_rad_s[k],
            }
        )
    eef_p, eef_q = rm.relative(*frames[-2], *frames[-1])
    return base_p, base_q, joints, eef_p, eef_q


def self_collisions(chain: Chain, joints, capsules, poses, tool: Tool | None = None) -> tuple:
    """(checked, never, coarse, narrowed, always) link-name pairs, sampled on MuJoCo's geometry
    and classified as for robosuite's arms (`robot_model.classify_pairs`) over `poses` (the
    start and the failsafe pose), a narrowed range searched for wherever one is needed."""
    chain.d.qpos[:] = chain.m.qpos0
    geoms = chain.geoms_of_links()
    sampled = rm.sample_pair_distances(
        chain.m, chain.d, chain.qpos, joints, geoms, len(chain.links)
    )
    at_poses = [world_capsules(chain, capsules, q) for q in poses]

    def refine(links: set[int]):
        """The links fitted finer (`capsules` changed in place)."""
        fine = {chain.links[i] for i in links}
        capsules.update({k: v for k, v in link_capsules(chain, fine, tool).items() if k in fine})
        return [world_capsules(chain, capsules, q) for q in poses]

    def narrow(pair):
        return rm.narrow_range(chain.m, chain.d, chain.qpos, joints, geoms, pair, poses)

    return rm.classify_pairs(sampled, chain.links, joints, at_poses, narrow, refine)


def world_capsules(chain: Chain, capsules: dict, q) -> list[list]:
    """Per link index, its capsules in the world at arm joints `q`."""
    chain.set_q(q)
    out = []
    for li, link in enumerate(chain.links):
        p, r = chain.frame(li)
        out.append([(p + r @ a, p + r @ b, rad) for a, b, rad in capsules[link]])
    return out


def load(
    path: Path, urdf: bool, tip: str | None = None, tool: Tool | None = None
) -> tuple[mujoco.MjModel, dict[str, float]]:
    """The compiled model (with `tool` below body `tip`, `add_tool`), and the URDF's joint
    speed limits by joint name (none for an MJCF); a ValueError names the file and what MuJoCo
    said."""
    if not path.is_file():
        raise ValueError(f"--{'urdf' if urdf else 'mjcf'}: no file {path}")
    try:
        if tool is not None:
            spec, speeds = spec_of(path, urdf)
            add_tool(spec, tip, tool)
            return spec.compile(), speeds
        if not urdf:
            return mujoco.MjModel.from_xml_path(str(path)), {}
        text, speeds = urdf_for_mujoco(path)
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", dir=path.parent) as f:
            f.write(text)
            f.flush()
            return mujoco.MjModel.from_xml_path(f.name), speeds
    except (ValueError, ET.ParseError) as e:  # MuJoCo's compile errors are ValueErrors
        raise ValueError(f"{path}: {e}") from None


def urdf_for_mujoco(path: Path) -> tuple[str, dict[str, float]]:
    """The URDF as MuJoCo's parser takes it: visual elements dropped, `package://` and
    relative mesh paths made absolute (a package is the nearest ancestor directory of that
    name), fixed links kept as bodies; and each joint's `<limit velocity>`."""
    root = ET.parse(path).getroot()
    for link in root.iter("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
    for mesh in root.iter("mesh"):
        mesh.set("filename", str(resolve_mesh(path, mesh.get("filename", ""))))
    speeds = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if limit is not None and limit.get("velocity"):
            speeds[joint.get("name")] = float(limit.get("velocity"))
    ext = ET.SubElement(root, "mujoco")
    ET.SubElement(ext, "compiler", strippath="false", fusestatic="false", discardvisual="true")
    return ET.tostring(root, encoding="unicode"), speeds


def resolve_mesh(urdf: Path, filename: str) -> Path:
    if filename.startswith("package://"):
        package, _, rest = filename.removeprefix("package://").partition("/")
        for up in urdf.resolve().parents:
            if (up / package).is_dir():
                return up / package / rest
            if up.name == package:
                return up / rest
        raise ValueError(f"mesh {filename}: no directory {package!r} above {urdf}")
    if filename.startswith("file://"):
        filename = filename.removeprefix("file://")
    found = (urdf.parent / filename).resolve()
    if not found.is_file():
        raise ValueError(f"mesh {filename}: no file {found}")
    return found


def model_name(m) -> str:
    """The MJCF's `<mujoco model=...>` (a URDF's robot name)."""
    return bytes(m.names).split(b"\0", 1)[0].decode()


def pose_arg(text: str | None, n: int, flag: str) -> np.ndarray | None:
    if text is None:
        return None
    try:
        q = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise ValueError(f"{flag}: {text!r} is not {n} comma-separated numbers (rad)") from None
    if len(q) != n or not np.all(np.isfinite(q)):
        raise ValueError(f"{flag}: {len(q)} values for an arm of {n} joints (rad, finite)")
    return q


def export(
    out: Path,
    file: Path,
    base: str,
    tip: str,
    urdf: bool = False,
    name: str | None = None,
    home: str | None = None,
    failsafe: str | None = None,
    velocity_rad_s: str | None = None,
    tool: str | None = None,
    log=print,
) -> dict:
    """Write `<name>.urdf`, `.srdf`, `.scene.json` and `.cell.json` into `out` (module docs)
    and return the scene document; a ValueError names the flag, body, joint or pose at fault.
    `tool`: `--tool`'s capsule (`Tool.parse`), held below the tip."""
    held = Tool.parse(tool) if tool is not None else None
    m, speeds = load(file, urdf)
    chain = read_chain(m, base, tip)
    if held is not None:  # the chain checked, the tool goes below its tip
        m, speeds = load(file, urdf, tip, held)
        chain = read_chain(m, base, tip)
    n = len(chain.joints)
    names = [name_of(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in chain.joints]
    speed = joint_speeds(velocity_rad_s, names, speeds)
    model = name or model_name(m) or file.stem
    others = (
        [p.name for p in out.glob("*.urdf") if p.name != f"{model}.urdf"] if out.is_dir() else []
    )
    if others:
        raise ValueError(f"--out: {out} holds another model ({others[0]}); a model has its own")
    q_home, q_safe = poses(chain, home, failsafe)  # q_safe: left, center, right
    log(f"ikq-export-model: {model}: {n} joints ({', '.join(names)}); fitting capsules")
    capsules = link_capsules(chain, tool=held)
    base_p, base_q, joints, eef_p, eef_q = urdf_joints(chain, [float(v) for v in speed])
    log(f"ikq-export-model: {model}: sampling self-collisions ({rm.ACM_SAMPLES} configurations)")
    checked, never, coarse, narrowed, always = self_collisions(
        chain, joints, capsules, [q_home, *q_safe], held
    )
    arm = SimpleNamespace(model_name=model, links=chain.links)
    source = f"{file.name} (MuJoCo's compiled {'URDF' if urdf else 'MJCF'})"
    files = {}
    files["urdf"] = rm.write_urdf(
        arm, joints, base_p, base_q, eef_p, eef_q, capsules, source, tool=held is not None
    )
    files["srdf"] = rm.write_srdf(arm, never, coarse, narrowed, always, source)
    scene = scene_document(model, file, base, tip, q_home, q_safe, len(checked), held)
    files["scene.json"] = json.dumps(scene, indent=2) + "\n"
    cell = {"about": f"the fixed bodies of {file.name}", "environment": cell_boxes(chain)}
    files["cell.json"] = json.dumps(cell, indent=2) + "\n"
    # the loader checks the failsafe pose, then the start is checked in what it loaded
    what = "--failsafe" if failsafe else "--home (also the failsafe pose)"
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out) as tmp:  # into `out` only once the loader takes it
        for suffix, text in files.items():
            (Path(tmp) / f"{model}.{suffix}").write_text(text)
        try:
            start = SimpleNamespace(robot=f"{model}: --home", initial_q_rad=tuple(q_home))
            rm.verify(Path(tmp), start)
        except RuntimeError as e:
            raise ValueError(f"{what}: {e}".replace(tmp, str(out))) from None
        for suffix in files:
            (Path(tmp) / f"{model}.{suffix}").replace(out / f"{model}.{suffix}")
    return scene


def scene_document(model, file: Path, base, tip, q_home, q_safe, checked: int, tool) -> dict:
    """`<name>.scene.json`: where the model comes from, its start, controller, self-collision
    counts, failsafe pose and the held tool (none: no `tool` key)."""
    return {
        "model": model,
        "generated_by": "ikq-export-model (python-sim/src/ikq_sim/export/any_arm.py)",
        "source": {
            "file": file.name,
            "sha256": hashlib.sha256(file.read_bytes()).hexdigest(),
            "mujoco": mujoco.__version__,
            "base": base,
            "tip": tip,
        },
        "enclose_margin_m": rm.ENCLOSE_MARGIN_M,
        "home_rad": q_home.tolist(),
        "controller": task_model.controller_block(),
        "self_collision": {
            "srdf": f"{model}.srdf",
            "checked_pairs": checked,
            "samples": rm.ACM_SAMPLES,
            "never_close_m": rm.ACM_NEVER_CLOSE_M,
            "never_touch_m": rm.ACM_NEVER_TOUCH_M,
        },
        "failsafe": {
            "about": "the --failsafe poses (one stands under the three names; default the "
            "start); with no table the corrector heads for the nearest one clear of the buffer",
            "presets_rad": dict(
                zip(("left", "center", "right"), [q.tolist() for q in q_safe], strict=True)
            ),
            "table_center_y_m": 0.0,
            "table_width_m": 0.0,
        },
        **({"tool": tool.json()} if tool is not None else {}),
    }


def joint_speeds(flag: str | None, names: list[str], in_file: dict[str, float]) -> np.ndarray:
    """The joints' speed limits (rad/s): `--velocity-rad-s` (one value for every joint, or one
    per joint), else the file's; a ValueError where neither gives them or one is out of range."""
    n = len(names)
    if flag:
        speed = pose_arg(",".join([flag] * n) if "," not in flag else flag, n, "--velocity-rad-s")
    else:
        missing = [j for j in names if j not in in_file]
        if missing:
            raise ValueError(
                "--velocity-rad-s: the file gives no speed limit for "
                f"{', '.join(missing)}; give one value or one per joint (rad/s)"
            )
        speed = np.array([in_file[j] for j in names])
    if np.any(speed <= 0) or np.any(speed > 20):
        raise ValueError(f"--velocity-rad-s: {speed.tolist()} is outside (0, 20] rad/s")
    return speed


def poses(chain: Chain, home: str | None, failsafe: str | None) -> tuple[np.ndarray, list]:
    """The start pose (`--home`, else the file's keyframe `home`, else its default pose) and the
    failsafe presets left, center, right (`--failsafe`: one pose, standing for all three, or
    three separated by ';'; else the start), each inside the joint ranges."""
    m, n = chain.m, len(chain.joints)
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
    default = m.key_qpos[key][chain.qpos] if key >= 0 else m.qpos0[chain.qpos]
    q_home = pose_arg(home, n, "--home")
    q_home = default.copy() if q_home is None else q_home
    within_limits(chain, q_home, "--home" if home else "the default pose (give --home)")
    texts = failsafe.split(";") if failsafe is not None else []
    if len(texts) not in (0, 1, 3):
        raise ValueError(f"--failsafe: one pose or three separated by ';', got {len(texts)}")
    q_safe = [pose_arg(t, n, "--failsafe") for t in texts] or [q_home]
    for q in q_safe:
        within_limits(chain, q, "--failsafe")
    return q_home, q_safe * (3 // len(q_safe))


def within_limits(chain: Chain, q: np.ndarray, flag: str) -> None:
    """A ValueError naming the first joint of `q` outside its range."""
    m = chain.m
    for k, j in enumerate(chain.joints):
        lo, hi = m.jnt_range[j]
        if m.jnt_limited[j] and not lo <= q[k] <= hi:
            raise ValueError(
                f"{flag}: joint {name_of(m, mujoco.mjtObj.mjOBJ_JOINT, j)!r} at {q[k]:.4f} rad is "
                f"outside its range [{lo:.4f}, {hi:.4f}]"
            )
