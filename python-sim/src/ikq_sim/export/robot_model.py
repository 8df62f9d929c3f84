"""`ikq-export-model`: write the corrector's robot model from the MJCF robosuite compiles.

Reads the compiled MuJoCo model of the task for one arm (`--robot`: the Kinova3 + Robotiq85 or
the Panda + its gripper, holding the peg, mounted where the task mounts it, see
`ikq_sim.task_model`) and writes, into --out (default: the shipped `models/<robot>/`):

- `<robot>_peg.urdf`: link frames, joint axes, position limits, velocity limits, and one
  collision capsule per link that encloses that link's MuJoCo collision geometry (vertices of
  the collision meshes, corners of boxes; the gripper in its closed-on-peg and fully closed
  states; the peg itself), grown by a small margin.
- `<robot>_peg.visual.npz`: the robot's visual meshes per link, decimated, for drawing only
  (`ikq_sim.export.visual_meshes`).
- `<robot>_peg.scene.json`: the fixed environment (table, mount) as boxes, the self-collision
  pairs to check (allowed-collision matrix made by sampling, like MoveIt's SRDF), the three
  failsafe presets, and where they came from.

Regenerating is deterministic (fixed seed); a test fails when the committed files are stale.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np

from ikq_sim import arms, task_model
from ikq_sim.corrected import default_buffer_m
from ikq_sim.env.metrics import geom_distance
from ikq_sim.export import arm_poses, visual_meshes
from ikq_sim.export.arm_poses import build_env

ENCLOSE_MARGIN_M = 0.002
ACM_SAMPLES = 4000
ACM_SEED = 7
# The URDF name of the held tool's collision (the peg; the corrector's `TOOL_SHAPE`: a model
# loaded with `tool=False` leaves it out).
TOOL_SHAPE = "tool"
# A geom pair this close in every sampled configuration is in contact by construction (a
# wrist cover against the hand it turns with): "Always", not checked, its contacts excluded.
ACM_ALWAYS_TOUCH_M = 0.001
ACM_NEVER_CLOSE_M = 0.03  # a link pair whose MuJoCo geometry never comes this close is skipped
ACM_NEVER_TOUCH_M = 0.005  # ... or never this close, when its capsules start inside the buffer
FAILSAFE_CLEARANCE_M = 0.10  # presets must clear the table and the mount by this much
# An arm derived from robosuite gets two capsules on a link where they enclose less than this
# fraction of one capsule's volume (the Panda's hand-chosen splits save 6-44 %).
AUTO_SPLIT_VOLUME_RATIO = 0.85
AUTO_MAX_CAPSULES = 4
# The links of a pair that touches and whose capsules are inside the buffer at a task pose are
# fitted finer before anything else is tried (`classify_pairs`'s `refine`): split while a split
# saves any 3 % of the volume, up to 8 capsules a link.
FINE = {"max_capsules": 8, "ratio": 0.97}
# A pair that touches, with capsules inside the buffer at a task pose, gets a joint range that
# keeps it apart (`narrowed_range`): the grid of that joint, and of each other joint between.
NARROW_GRID = 121
NARROW_OTHER_GRID = 24


def fmt(x: float) -> str:
    return repr(float(x)) if x != 0 else "0"


def vec(v) -> str:
    return " ".join(fmt(x) for x in v)


def quat_to_rpy(q: np.ndarray) -> np.ndarray:
    """MuJoCo quaternion (w, x, y, z) -> URDF roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, q)
    r = mat.reshape(3, 3)
    # atan2 of the sine and the cosine, not asin: near pitch = ±pi/2 asin loses half the digits
    # (1.5707963057 for pi/2, 2e-8 rad, the UR5e's wrist frames 3e-8 m off MuJoCo's)
    pitch = math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0]))
    if abs(r[2, 0]) < 1 - 1e-12:
        roll = math.atan2(r[2, 1], r[2, 2])
        yaw = math.atan2(r[1, 0], r[0, 0])
    else:  # gimbal lock: put everything in yaw
        roll = 0.0
        yaw = math.atan2(-r[0, 1], r[1, 1])
    return np.array([roll, pitch, yaw])


def body_pose(m, d, body: str) -> tuple[np.ndarray, np.ndarray]:
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body)
    return d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()


def relative(pa, ra, pb, rb) -> tuple[np.ndarray, np.ndarray]:
    """Pose of frame b in frame a (position, quaternion wxyz)."""
    p = ra.T @ (pb - pa)
    r = ra.T @ rb
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, r.reshape(-1))
    return p, q


def geom_points_world(m, d, g: int) -> np.ndarray:
    """Points whose convex hull contains the geom (mesh vertices, box corners, capsule ends)."""
    pos, rot = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)
    t = m.geom_type[g]
    size = m.geom_size[g]
    if t == mujoco.mjtGeom.mjGEOM_MESH:
        mid = m.geom_dataid[g]
        adr, n = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
        local = m.mesh_vert[adr : adr + n]
    elif t == mujoco.mjtGeom.mjGEOM_BOX:
        local = (
            np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * size
        )
    elif t == mujoco.mjtGeom.mjGEOM_CYLINDER:  # rims as circumscribed polygons
        rim = circumscribed_circle(size[0])
        local = np.concatenate([np.c_[rim, np.full(len(rim), z)] for z in (-size[1], size[1])])
    elif t in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE):
        half = size[1] if t == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0
        ball = circumscribed_sphere(size[0])
        local = np.concatenate([ball + [0.0, 0.0, z] for z in (-half, half)])
    else:
        raise ValueError(f"unsupported collision geom type {t} for geom {g}")
    return pos + local @ rot.T


CIRCLE_SIDES = 24


def circumscribed_circle(r: float) -> np.ndarray:
    """A polygon (x, y) that encloses the circle of radius r: CIRCLE_SIDES vertices at
    r / cos(pi / CIRCLE_SIDES)."""
    a = np.linspace(0.0, 2 * math.pi, CIRCLE_SIDES, endpoint=False)
    return np.c_[np.cos(a), np.sin(a)] * (r / math.cos(math.pi / CIRCLE_SIDES))


def circumscribed_sphere(r: float) -> np.ndarray:
    """Points whose convex hull encloses the ball of radius r: circumscribed polygons on
    latitude rings every pi / 8 (the poles included), each ring's radius grown so its band's
    faces stay outside the ball."""
    rings = np.linspace(-math.pi / 2, math.pi / 2, 9)
    grow = r / (math.cos(math.pi / 16) * math.cos(math.pi / CIRCLE_SIDES))
    out = []
    for lat in rings:
        ring = circumscribed_circle(1.0) * math.cos(math.pi / CIRCLE_SIDES) * math.cos(lat)
        out.append(np.c_[ring, np.full(len(ring), math.sin(lat))] * grow)
    return np.concatenate(out)


def fit_capsule(points: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray, float]:
    """A capsule (segment a-b, radius) that encloses every point: tries the principal direction
    and the frame's axes, keeps the smallest. The radius is the largest distance from the axis,
    the segment as short as that radius allows."""
    _, _, vt = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
    fits = [_fit_along(points, axis, margin) for axis in (vt[0], *np.eye(3))]
    return min(fits, key=lambda f: capsule_volume(*f))


def _fit_along(points: np.ndarray, axis: np.ndarray, margin: float):
    c = points.mean(axis=0)
    rel = points - c
    t = rel @ axis
    perp = rel - np.outer(t, axis)
    # centre the axis in the cross-section (move towards the farthest point, shrinking steps)
    for step in np.geomspace(0.2, 1e-4, 60):
        rho = np.linalg.norm(perp, axis=1)
        shift = perp[np.argmax(rho)] * step
        c = c + shift
        perp = perp - shift
    rel = points - c
    t = rel @ axis
    perp = rel - np.outer(t, axis)
    rho = np.linalg.norm(perp, axis=1)
    r = float(rho.max())
    slack = np.sqrt(np.maximum(r * r - rho * rho, 0.0))
    t_hi = float(np.max(t - slack))
    t_lo = float(np.min(t + slack))
    if t_lo > t_hi:
        t_lo = t_hi = 0.5 * (t_lo + t_hi)
    return c + t_lo * axis, c + t_hi * axis, r + margin


def capsule_volume(a, b, r) -> float:
    return math.pi * r * r * float(np.linalg.norm(b - a)) + 4.0 / 3.0 * math.pi * r**3


def fit_two_capsules(hulls: list[np.ndarray], axis: int, margin: float):
    """Split the points of `hulls` (each a geom's points, MuJoCo colliding with their convex
    hull) across `axis` where two enclosing capsules have the least volume (the gripper: palm
    and closed fingers). Each capsule then also encloses where the hulls' edges cross the cut,
    so the two hold every hull whole, not only its vertices (a face that spans the cut would
    otherwise bulge out between them)."""
    points = np.concatenate(hulls)
    best = None
    for cut in np.quantile(points[:, axis], np.linspace(0.15, 0.85, 29)):
        parts = points[points[:, axis] <= cut], points[points[:, axis] > cut]
        if min(len(p) for p in parts) < 8:
            continue
        caps = [fit_capsule(p, margin) for p in parts]
        vol = sum(capsule_volume(*c) for c in caps)
        if best is None or vol < best[0]:
            best = (vol, caps, parts, cut)
    _, caps, parts, cut = best
    crossing = np.concatenate([hull_cut(h, axis, cut) for h in hulls] or [np.zeros((0, 3))])
    for i, part in enumerate(parts):
        if not capsule_encloses(*caps[i], crossing):
            caps[i] = fit_capsule(np.concatenate([part, crossing]), margin)
    assert all(capsule_encloses(*c, p) for c, p in zip(caps, parts, strict=True))
    assert all(capsule_encloses(*c, crossing) for c in caps)
    return caps


def hull_cut(points: np.ndarray, axis: int, cut: float) -> np.ndarray:
    """Where the edges of the convex hull of `points` cross the plane `axis` = `cut` (an end on
    the plane counts)."""
    from scipy.spatial import ConvexHull

    side = points[:, axis] - cut
    if np.all(side <= 0) or np.all(side > 0):
        return np.zeros((0, 3))
    hull = ConvexHull(points)
    edges = {
        tuple(sorted((s[i], s[j]))) for s in hull.simplices for i, j in ((0, 1), (1, 2), (0, 2))
    }
    out = []
    for i, j in edges:
        # parts split at side <= 0 | side > 0: a vertex on the plane belongs to both
        if (side[i] <= 0 < side[j]) or (side[j] <= 0 < side[i]):
            t = side[i] / (side[i] - side[j])
            out.append(points[i] + t * (points[j] - points[i]))
    return np.asarray(out).reshape(-1, 3)


def capsule_encloses(a, b, r, points, tol=1e-9) -> bool:
    ab = b - a
    denom = float(ab @ ab)
    s = np.clip(((points - a) @ ab) / denom, 0, 1) if denom > 0 else np.zeros(len(points))
    closest = a + np.outer(s, ab)
    return bool(np.all(np.linalg.norm(points - closest, axis=1) <= r + tol))


def finger_path(env, steps: int = 600, every: int = 30) -> list[np.ndarray]:
    """Finger joint states along the gripper's own motion, arm frozen: fully open from closed,
    then closed again (MuJoCo's linkage and contacts; every `every` physics steps)."""
    m, d = env.mj_model, env.mj_data
    robot = env.robots[0]
    act = robot._ref_actuators_indexes_dict[robot.get_gripper_name("right")]
    arm_q = d.qpos[env.arm_qpos_idx].copy()
    states = []
    for end in (0, 1):  # the actuators' open end, then their closed end
        for i in range(steps):
            d.qpos[env.arm_qpos_idx] = arm_q
            d.qvel[env.arm_qvel_idx] = 0.0
            d.ctrl[act] = m.actuator_ctrlrange[act][:, end]
            mujoco.mj_step(m, d)
            if i % every == 0:
                states.append(d.qpos[env.gripper_qpos_idx].copy())
    return states


# What the exported cell file is (its `about`, for a reader).
CELL_ABOUT = (
    "The reach task's cell: robosuite's table and the arm's mount, in the world frame "
    "(written by ikq-export-model with the arm)"
)


def export(out: Path, arm: task_model.Arm | str = task_model.DEFAULT_ARM, log=print) -> dict:
    """Write the URDF, SRDF, scene JSON, cell JSON (the table and the mount: the fixed bodies
    the arm is exported among) and visual meshes of `arm` into `out`, each section
    from MuJoCo's compiled model of the task (`build_env`), and return the scene document. An
    arm derived from robosuite (`ikq_sim.robosuite_arms`) first gets its start and failsafe
    poses (`arm_poses.find_poses`)."""
    arm = arms.arm(arm) if isinstance(arm, str) else arm
    if arm.split_axis == "auto":
        log(f"ikq-export-model: {arm.robot}: finding the start and failsafe poses")
        env = build_env(arm)
        m, d = env.mj_model, env.mj_data
        capsules = link_capsules(env, m, d, arm)
        sampled, always = sampled_min_distances(env, m, d, kinematic_chain(env, m, d, arm)[2], arm)
        # the pairs the allowed-collision matrix will check whatever the poses (they touch and
        # are not in contact by construction)
        touching = [p for p, v in sampled.items() if v < ACM_NEVER_TOUCH_M and p not in always]

        geoms = geoms_of_links(env, arm)
        moving = [g for li in range(1, len(arm.links)) for g in geoms[li]]
        fromto = np.zeros(6)

        def mujoco_clearance_m(q) -> float:
            """MuJoCo's, from the table and the mount and over the self pairs that touch (a
            pair that never comes within ACM_NEVER_TOUCH_M is never checked, whatever its
            distance: a cover 7 mm from the next link by construction)."""
            d.qpos[env.arm_qpos_idx] = q
            mujoco.mj_kinematics(m, d)
            pairs = [(g, e) for g in moving for e in env.scene_geoms.env_geoms]
            pairs += [(g1, g2) for i, j in touching for g1 in geoms[i] for g2 in geoms[j]]
            return min(geom_distance(m, d, a, b, 0.5, fromto) for a, b in pairs)

        def self_clearance_m(q) -> float:  # the capsules' own, over the pairs that touch
            at = world_segments(env, m, d, arm, capsules, q)
            return min((capsule_distance(at[i], at[j]) for i, j in touching), default=np.inf)

        poses = arm_poses.find_poses(
            build_env(task_model.DEFAULT_ARM), env, arm, mujoco_clearance_m, self_clearance_m
        )
        arm = replace(
            arm,
            initial_q_rad=tuple(poses["initial"]),
            failsafe_q_rad={k: tuple(poses[k]) for k in ("left", "center", "right")},
        )
    log(f"ikq-export-model: {arm.robot}: fitting capsules and sampling self-collisions")
    env = build_env(arm)
    m, d = env.mj_model, env.mj_data
    arm_bodies = arm.body_names()
    world_base_p, base_q, joints, eef_p, eef_q = kinematic_chain(env, m, d, arm)
    capsules = link_capsules(env, m, d, arm)
    env_boxes = environment_boxes(env, m, d)
    checked, never, coarse, narrowed, always = allowed_collisions(env, m, d, joints, arm, capsules)

    out.mkdir(parents=True, exist_ok=True)
    urdf = write_urdf(arm, joints, world_base_p, base_q, eef_p, eef_q, capsules)
    (out / f"{arm.model_name}.urdf").write_text(urdf)
    table = next(b for b in env_boxes if b["id"] == "table")
    scene = {
        "model": arm.model_name,
        "generated_by": "ikq-export-model (python-sim/src/ikq_sim/export/robot_model.py)",
        "source": {
            "robosuite": __import__("robosuite").__version__,
            "mujoco": mujoco.__version__,
            "robot": arm.robot,
            "gripper": arm.gripper,
        },
        "enclose_margin_m": ENCLOSE_MARGIN_M,
        "home_rad": list(arm.initial_q_rad),
        "controller": task_model.controller_block(),
        **(
            {"contact_excludes": [list(b) for pair in sorted(always) for b in always[pair]]}
            if always
            else {}
        ),
        "self_collision": {  # the pairs themselves: <robot>_peg.srdf
            "srdf": f"{arm.model_name}.srdf",
            "checked_pairs": len(checked),
            "samples": ACM_SAMPLES,
            "never_close_m": ACM_NEVER_CLOSE_M,
            "never_touch_m": ACM_NEVER_TOUCH_M,
        },
        "failsafe": {
            "presets_rad": {k: list(v) for k, v in arm.failsafe_q_rad.items()},
            "table_center_y_m": table["center_m"][1],
            "table_width_m": 2 * (table["half_extents_m"][1] - ENCLOSE_MARGIN_M),
            "side_link": "eef",
            "clearance_m": FAILSAFE_CLEARANCE_M,
        },
    }
    (out / f"{arm.model_name}.scene.json").write_text(json.dumps(scene, indent=2) + "\n")
    cell = {"about": CELL_ABOUT, "environment": env_boxes}
    (out / f"{arm.model_name}.cell.json").write_text(json.dumps(cell, indent=2) + "\n")
    (out / f"{arm.model_name}.srdf").write_text(write_srdf(arm, never, coarse, narrowed, always))
    meshes = visual_meshes.visual_meshes(env, arm_bodies, list(arm.links), arm.initial_q_rad)
    visual_meshes.write(out / f"{arm.model_name}.visual.npz", meshes)
    verify(out, arm)
    return scene


def verify(out: Path, arm: task_model.Arm) -> None:
    """Load what was written as the corrector does (`ikinqp.Corrector`: it refuses a failsafe
    preset inside the buffer) and check the start pose is clear of the buffer in the model; a
    RuntimeError names the pair and the distance."""
    import ikinqp

    try:
        core = ikinqp.Corrector(str(out))
    except ValueError as e:
        raise RuntimeError(f"the corrector refuses the model written to {out}: {e}") from None
    buffer_m = core.params()["buffer_m"]
    clear_m, pair = core.clearance(np.asarray(arm.initial_q_rad), [])
    if clear_m < buffer_m:
        raise RuntimeError(
            f"{arm.robot}: its start pose is {clear_m:.4f} m from {pair} in the written model, "
            f"inside the {buffer_m} m buffer"
        )


def kinematic_chain(env, m, d, arm: task_model.Arm):
    """The base pose, the joints (origins, axes, limits) and the eef offset, from MuJoCo's
    body frames with every arm joint at zero."""
    p = task_model.ROBOT_PREFIX
    arm_bodies = arm.body_names()
    links = arm.links
    world_base_p, world_base_r = body_pose(m, d, arm_bodies[0])
    base_q = np.zeros(4)
    mujoco.mju_mat2Quat(base_q, world_base_r.reshape(-1))
    # joint frames are body frames at q = 0: compute them with all arm joints at zero
    d.qpos[env.arm_qpos_idx] = 0.0
    mujoco.mj_forward(m, d)
    frames = [body_pose(m, d, b) for b in arm_bodies] + [body_pose(m, d, task_model.EEF_BODY)]
    joints = []
    for i, jname in enumerate(arm.joints):
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, p + jname)
        if np.linalg.norm(m.jnt_pos[jid]) > 1e-12:
            raise RuntimeError(f"joint {jname} has an offset anchor; the exporter assumes none")
        origin_p, origin_q = relative(*frames[i], *frames[i + 1])
        limited = bool(m.jnt_limited[jid])
        lo, hi = (
            m.jnt_range[jid]
            if limited
            else (-task_model.CONTINUOUS_RANGE_RAD, task_model.CONTINUOUS_RANGE_RAD)
        )
        narrow_lo, narrow_hi = arm.model_limits_rad.get(jname, (None, None))
        if narrow_lo is not None or narrow_hi is not None:
            lo = lo if narrow_lo is None else max(lo, narrow_lo)
            hi = hi if narrow_hi is None else min(hi, narrow_hi)
            limited = True
        joints.append(
            {
                "name": jname,
                "parent": links[i],
                "child": links[i + 1],
                "xyz": origin_p,
                "rpy": quat_to_rpy(origin_q),
                "axis": m.jnt_axis[jid],
                "lower": float(lo),
                "upper": float(hi),
                "limited": limited,
                "velocity": arm.velocity_limits_rad_s[i],
            }
        )
    eef_p, eef_q = relative(*frames[-2], *frames[-1])
    return world_base_p, base_q, joints, eef_p, eef_q


def link_capsules(env, m, d, arm: task_model.Arm, fine=frozenset()) -> dict:
    """Per link, capsules that enclose its MuJoCo collision geometry (the gripper in every
    finger state, plus the peg), in the link frame; an arm derived from robosuite gets the
    links named in `fine` fitted finer (`FINE`)."""
    arm_bodies, links = arm.body_names(), arm.links
    q_home = np.asarray(arm.initial_q_rad)
    d.qpos[env.arm_qpos_idx] = q_home
    mujoco.mj_forward(m, d)
    sg = env.scene_geoms
    capsules: dict[str, list[tuple[np.ndarray, np.ndarray, float]]] = {}
    for li, body in enumerate(arm_bodies):
        bp, br = body_pose(m, d, body)
        hulls = [
            (geom_points_world(m, d, g) - bp) @ br
            for g, link in sg.robot_link.items()
            if link == li
        ]
        if not hulls:  # a link with no collision geometry of its own (the Jaco's link_7)
            capsules[links[li]] = []
            continue
        local = np.concatenate(hulls)
        one = fit_capsule(local, ENCLOSE_MARGIN_M)
        assert capsule_encloses(*one, local)
        if arm.split_axis == "auto":
            capsules[links[li]] = tightest(hulls, one, **(FINE if links[li] in fine else {}))
        elif links[li] in arm.split_axis:
            axis = arm.split_axis[links[li]]
            capsules[links[li]] = fit_two_capsules(hulls, axis=axis, margin=ENCLOSE_MARGIN_M)
        else:
            capsules[links[li]] = [one]
    # gripper: union over every finger state the fingers reach (eef frame): closed on the peg,
    # fully closed, and the whole way open and closed again as MuJoCo moves the linkage (the
    # under-actuated fingers swing along it), so the capsules hold whatever the fingers do.
    gripper_geoms = [
        g for g, link in sg.robot_link.items() if link == len(arm_bodies) and g != env.peg_geom_id
    ]
    pts = []
    closed = env.closed_gripper_qpos
    fully = np.array(
        [
            m.jnt_range[m.dof_jntid[i]][1] if m.jnt_limited[m.dof_jntid[i]] else 0.0
            for i in env.gripper_qpos_idx
        ]
    )
    for gq in (closed, fully, 0.5 * (closed + fully), *finger_path(env)):
        d.qpos[env.gripper_qpos_idx] = gq
        mujoco.mj_forward(m, d)
        ep, er = body_pose(m, d, task_model.EEF_BODY)
        for g in gripper_geoms:
            pts.append((geom_points_world(m, d, g) - ep) @ er)
    d.qpos[env.gripper_qpos_idx] = closed
    mujoco.mj_forward(m, d)
    gripper_caps = fit_two_capsules(pts, axis=2, margin=ENCLOSE_MARGIN_M)
    peg_a, peg_b = np.array(task_model.PEG_FROM_LOCAL_M), np.array(task_model.PEG_TO_LOCAL_M)
    capsules["eef"] = [*gripper_caps, (peg_a, peg_b, task_model.PEG_RADIUS_M + ENCLOSE_MARGIN_M)]
    return capsules


def tightest(
    hulls: list[np.ndarray],
    one,
    max_capsules: int = AUTO_MAX_CAPSULES,
    ratio: float = AUTO_SPLIT_VOLUME_RATIO,
) -> list:
    """Capsules that together hold every hull whole, chosen from the geometry: starting from
    the one capsule `one`, the capsule whose split across a link-frame axis saves the most
    volume is split while the two enclose less than `ratio` of it, up to `max_capsules` (a
    straight tube stays one; a flange disc becomes strips; a link joining two housings at an
    angle becomes two)."""
    pieces = [(one, [h for h in hulls if len(h)])]
    while len(pieces) < max_capsules:
        best = None
        for i, (cap, piece) in enumerate(pieces):
            split = best_split(piece)
            if split is None:
                continue
            saving = capsule_volume(*cap) - sum(capsule_volume(*c) for c, _ in split)
            if sum(capsule_volume(*c) for c, _ in split) < ratio * capsule_volume(*cap) and (
                best is None or saving > best[0]
            ):
                best = (saving, i, split)
        if best is None:
            break
        _, i, split = best
        pieces[i : i + 1] = split
    caps = [cap for cap, _ in pieces]
    points = np.concatenate(hulls)
    assert all(any(capsule_encloses(*c, p[None]) for c in caps) for p in points)
    return caps


def best_split(piece: list[np.ndarray]):
    """The split of `piece` (convex hulls' vertices) across a link-frame axis whose two
    enclosing capsules have the least volume: [(capsule, hulls), (capsule, hulls)], each side's
    hulls cut at the plane (their vertices on that side and where their edges cross it), so
    each capsule holds its half of every hull whole; None when no cut leaves 8 points a side."""
    points = np.concatenate(piece)
    best = None
    for axis in range(3):
        for cut in np.quantile(points[:, axis], np.linspace(0.15, 0.85, 15)):
            sides = ([], [])
            for h in piece:
                crossing = hull_cut(h, axis, cut)
                below, above = h[h[:, axis] <= cut], h[h[:, axis] > cut]
                if len(below):
                    sides[0].append(np.concatenate([below, crossing]))
                if len(above):
                    sides[1].append(np.concatenate([above, crossing]))
            if min(sum(len(h) for h in side) for side in sides) < 8:
                continue
            split = [(fit_capsule(np.concatenate(side), ENCLOSE_MARGIN_M), side) for side in sides]
            volume = sum(capsule_volume(*c) for c, _ in split)
            if best is None or volume < best[0]:
                best = (volume, split)
    return None if best is None else best[1]


def environment_boxes(env, m, d) -> list[dict]:
    """The fixed environment (table, mount) as boxes grown by the enclosing margin."""
    sg = env.scene_geoms
    env_boxes = []
    for g in sg.env_geoms:
        name = sg.names[g]
        t = m.geom_type[g]
        size = m.geom_size[g].copy()
        if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
            size = np.array([size[0], size[0], size[1]])  # enclose the cylinder
        elif t != mujoco.mjtGeom.mjGEOM_BOX:
            raise RuntimeError(f"environment geom {name} has unsupported type {t}")
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, d.geom_xmat[g])
        env_boxes.append(
            {
                "id": name.replace("_collision", "").replace("_col", ""),
                "center_m": d.geom_xpos[g].tolist(),
                "half_extents_m": (size + ENCLOSE_MARGIN_M).tolist(),
                "quat_wxyz": q.tolist(),
            }
        )
    return env_boxes


def geoms_of_links(env, arm: task_model.Arm) -> dict[int, list[int]]:
    """Each link index's MuJoCo collision geoms."""
    robot_link = env.scene_geoms.robot_link
    return {li: [g for g, link in robot_link.items() if link == li] for li in range(len(arm.links))}


def sampled_min_distances(env, m, d, joints, arm: task_model.Arm) -> tuple[dict, dict]:
    """`sample_pair_distances` over the task's arm (its links' geoms, its qpos)."""
    return sample_pair_distances(
        m, d, env.arm_qpos_idx, joints, geoms_of_links(env, arm), len(arm.links)
    )


def sample_pair_distances(m, d, qpos, joints, geoms_of: dict, n_links: int) -> tuple[dict, dict]:
    """Per non-adjacent link pair (indices), its closest on MuJoCo's geometry (`geoms_of`: each
    link's geoms: meshes, gripper, tool) over ACM_SAMPLES seeded configurations of the arm's
    `qpos` inside the joint ranges, cut at ACM_NEVER_CLOSE_M; and the pairs in contact by
    construction (MoveIt's "Always"): those with a geom pair within ACM_ALWAYS_TOUCH_M in every
    sample, {pair: [(body, body), ...]} of those geoms."""
    rng = np.random.default_rng(ACM_SEED)
    limited = np.array([j["limited"] for j in joints])
    lo_s = np.where(limited, [j["lower"] for j in joints], -math.pi)
    hi_s = np.where(limited, [j["upper"] for j in joints], math.pi)
    link_pairs = [(i, j) for i in range(n_links) for j in range(i + 2, n_links)]
    min_d = dict.fromkeys(link_pairs, np.inf)
    overlapping: dict | None = None  # geom pairs that overlapped in every sample so far
    fromto = np.zeros(6)
    for _ in range(ACM_SAMPLES):
        d.qpos[qpos] = rng.uniform(lo_s, hi_s)
        mujoco.mj_kinematics(m, d)
        now = set()
        for pair in link_pairs:
            for g1 in geoms_of[pair[0]]:
                for g2 in geoms_of[pair[1]]:
                    dist = geom_distance(m, d, g1, g2, ACM_NEVER_CLOSE_M, fromto)
                    min_d[pair] = min(min_d[pair], dist)
                    if dist < ACM_ALWAYS_TOUCH_M:
                        now.add((pair, g1, g2))
        overlapping = now if overlapping is None else overlapping & now
    body = lambda g: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g])  # noqa: E731
    always: dict = {}
    for pair, g1, g2 in sorted(overlapping or ()):
        always.setdefault(pair, set()).add((body(g1), body(g2)))
    return min_d, {pair: sorted(bodies) for pair, bodies in always.items()}


def allowed_collisions(env, m, d, joints, arm: task_model.Arm, capsules: dict):
    """The link pairs to check for self-collision, sampled on MuJoCo's own geometry
    (`classify_pairs`) over the task's poses: the start and the failsafe presets (the loader
    refuses a preset inside the buffer). Only an arm derived from robosuite gets narrowed
    ranges (the hand-written ones carry theirs)."""
    sampled = sampled_min_distances(env, m, d, joints, arm)
    poses = (arm.initial_q_rad, *arm.failsafe_q_rad.values())
    at_poses = [world_segments(env, m, d, arm, capsules, q) for q in poses]
    if arm.split_axis != "auto":
        return classify_pairs(sampled, arm.links, joints, at_poses)

    def refine(links: set[int]):
        """The links fitted finer (`capsules` changed in place; the gripper's fit stays)."""
        fine = {arm.links[i] for i in links} - {"eef"}
        capsules.update({k: v for k, v in link_capsules(env, m, d, arm, fine).items() if k in fine})
        return [world_segments(env, m, d, arm, capsules, q) for q in poses]

    def narrow(pair):
        return narrowed_range(env, m, d, arm, joints, pair)

    return classify_pairs(sampled, arm.links, joints, at_poses, narrow, refine)


def classify_pairs(sampled, links, joints, at_poses, narrow=None, refine=None):
    """(checked, never close, capsules too coarse, {pair: the joint range that keeps it apart},
    {pair in contact by construction: its overlapping body pairs}) from `sampled`
    (`sample_pair_distances`) and each link's capsules in the world at the poses the model must
    hold (`at_poses`). A pair is checked when its geometry comes within ACM_NEVER_CLOSE_M in some
    sampled configuration; otherwise it never touches. A pair that does touch but whose capsules
    are inside the buffer at one of the poses is not checked where MuJoCo's geometry never came
    within ACM_NEVER_TOUCH_M, else gets a narrowed joint range from `narrow(pair)` where that
    finds one (`joints` is changed in place); where neither, it stays checked and the loader
    refuses the model, naming the pair (`verify`). Before any of that, `refine(links)` (when
    given) fits the links of every such pair finer and returns the capsules at the poses
    again: a pair whose finer capsules keep the buffer at every pose is checked as any other."""
    min_d, always = sampled
    for pair in always:  # in contact by construction: not checked, MuJoCo excludes it too
        del min_d[pair]

    def too_close(pair) -> bool:
        return any(
            capsule_distance(at[pair[0]], at[pair[1]]) < default_buffer_m() for at in at_poses
        )

    touching = [p for p, v in min_d.items() if v < ACM_NEVER_CLOSE_M]
    coarse_links = {i for pair in touching if too_close(pair) for i in pair}
    if refine is not None and coarse_links:
        at_poses = refine(coarse_links)
    # A pair whose capsules are inside the buffer already at a task pose cannot be kept out
    # of it by the corrector (it would hold the arm for ever). When MuJoCo's geometry of that
    # pair never came within ACM_NEVER_TOUCH_M in the samples, the pair is one that cannot
    # touch (the Panda's link5 and link7 stay 1.7-2.2 cm apart whatever joint 6 does, its hand
    # and link6 turn about joint 7 only), and it is not checked: MoveIt's setup assistant
    # disables pairs that never collide in its samples the same way.
    coarse: dict[tuple[str, str], float] = {}  # the pair -> its closest in the samples
    narrowed: dict[tuple[str, str], tuple] = {}  # the pair -> (joint, lower, upper)
    for pair in touching:
        close = too_close(pair)
        if close and min_d[pair] >= ACM_NEVER_TOUCH_M:
            coarse[(links[pair[0]], links[pair[1]])] = float(min_d[pair])
            del min_d[pair]
        elif close and narrow is not None:
            found = narrow(pair)
            if found is None:
                continue
            k, lo, hi = found
            joints[k].update(lower=lo, upper=hi, limited=True)
            narrowed[(links[pair[0]], links[pair[1]])] = (joints[k]["name"], lo, hi)
            del min_d[pair]
    checked = {(links[i], links[j]) for (i, j), v in min_d.items() if v < ACM_NEVER_CLOSE_M}
    never = {(links[i], links[j]) for (i, j), v in min_d.items() if v >= ACM_NEVER_CLOSE_M}
    named_always = {(links[i], links[j]): bodies for (i, j), bodies in always.items()}
    return checked, never, coarse, narrowed, named_always


def narrowed_range(env, m, d, arm: task_model.Arm, joints, pair) -> tuple | None:
    """A joint range that keeps link pair `pair` (indices) at least the corrector's default
    buffer_m apart on MuJoCo's geometry and holds every task pose: for each joint between the
    two links (with at most two others between them), its range on a NARROW_GRID-point grid,
    each point checked against a NARROW_OTHER_GRID-point grid of each other joint between
    them; the widest interval of points all at least the buffer apart that contains every task
    pose's value. (joint index, lower, upper), or None. The Panda's hand-found q6 >= 1.1 is
    this rule."""
    poses = [np.asarray(q) for q in (arm.initial_q_rad, *arm.failsafe_q_rad.values())]
    return narrow_range(m, d, env.arm_qpos_idx, joints, geoms_of_links(env, arm), pair, poses)


def narrow_range(m, d, qpos, joints, geoms: dict, pair, poses) -> tuple | None:
    """`narrowed_range` for an arm of joint addresses `qpos`, links' geoms `geoms`, and the
    poses `poses` to hold (the first is the one the other joints' grids vary about)."""
    i, j = pair
    between = list(range(i, j))  # joint k moves link k + 1
    fromto = np.zeros(6)

    def apart_m(q) -> float:
        d.qpos[qpos] = q
        mujoco.mj_kinematics(m, d)
        return min(
            geom_distance(m, d, g1, g2, ACM_NEVER_CLOSE_M, fromto)
            for g1 in geoms[i]
            for g2 in geoms[j]
        )

    best = None
    for k in between:
        others = [o for o in between if o != k]
        if len(others) > 2:
            continue
        grid = np.linspace(joints[k]["lower"], joints[k]["upper"], NARROW_GRID)
        other_grids = [
            np.linspace(joints[o]["lower"], joints[o]["upper"], NARROW_OTHER_GRID) for o in others
        ]
        safe = []
        for v in grid:
            q = poses[0].copy()
            q[k] = v
            worst = np.inf
            for combo in itertools.product(*other_grids):
                q[others] = combo
                worst = min(worst, apart_m(q))
            safe.append(worst >= default_buffer_m())
        values = [p[k] for p in poses]
        a = int(np.searchsorted(grid, min(values), side="right")) - 1
        b = int(np.searchsorted(grid, max(values), side="left"))
        if a < 0 or b >= len(grid) or not all(safe[a : b + 1]):
            continue
        while a > 0 and safe[a - 1]:
            a -= 1
        while b < len(grid) - 1 and safe[b + 1]:
            b += 1
        if best is None or grid[b] - grid[a] > best[2] - best[1]:
            best = (k, float(grid[a]), float(grid[b]))
    return best


def world_segments(env, m, d, arm: task_model.Arm, capsules: dict, q) -> list[list]:
    """Per link index, its capsules (start, end, radius) in the world at arm joints `q`."""
    d.qpos[env.arm_qpos_idx] = np.asarray(q)
    mujoco.mj_kinematics(m, d)
    out = []
    for body, link in zip([*arm.body_names(), task_model.EEF_BODY], arm.links, strict=True):
        p, r = body_pose(m, d, body)
        out.append([(p + r @ a, p + r @ b, rad) for a, b, rad in capsules[link]])
    return out


def capsule_distance(caps1, caps2) -> float:
    """The distance between two sets of capsules (start, end, radius)."""
    return min(
        (
            segment_distance(a1, b1, a2, b2) - r1 - r2
            for a1, b1, r1 in caps1
            for a2, b2, r2 in caps2
        ),
        default=np.inf,
    )


def segment_distance(p1, q1, p2, q2) -> float:
    """The distance between segments p1-q1 and p2-q2 (closest points by clamped projection)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    if a < 1e-15 and e < 1e-15:
        return float(np.linalg.norm(r))
    if a < 1e-15:
        s, t = 0.0, float(np.clip(f / e, 0.0, 1.0))
    else:
        c = float(d1 @ r)
        if e < 1e-15:
            s, t = float(np.clip(-c / a, 0.0, 1.0)), 0.0
        else:
            b = float(d1 @ d2)
            denom = a * e - b * b
            s = float(np.clip((b * f - c * e) / denom, 0.0, 1.0)) if denom > 1e-15 else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                s, t = float(np.clip(-c / a, 0.0, 1.0)), 0.0
            elif t > 1.0:
                s, t = float(np.clip((b - c) / a, 0.0, 1.0)), 1.0
    return float(np.linalg.norm((p1 + d1 * s) - (p2 + d2 * t)))


ROBOSUITE_SOURCE = "robosuite's compiled MJCF"


def write_srdf(arm, never, coarse, narrowed, always=None, source=ROBOSUITE_SOURCE) -> str:
    """The self-collision exclusions as MoveIt's SRDF `disable_collisions`: adjacent links
    (they share a joint), pairs never within ACM_NEVER_CLOSE_M in the samples ("Never"),
    pairs whose capsules start inside the buffer though MuJoCo's geometry never came within
    ACM_NEVER_TOUCH_M ("NeverTouch"), and pairs within ACM_ALWAYS_TOUCH_M in every sample
    ("Always": parts in contact by construction). Every other pair of links is checked. `arm`
    has the model's `links` and `model_name`; `source` says what it was exported from."""
    always = always or {}
    links = arm.links
    rows = [(links[i], links[i + 1], "Adjacent", "") for i in range(len(links) - 1)]
    rows += [(a, b, "Never", "") for a, b in sorted(never)]
    rows += [
        (a, b, "NeverTouch", f"  <!-- closest in the samples: {coarse[(a, b)]:.4f} m -->")
        for a, b in sorted(coarse)
    ]
    rows += [
        (
            a,
            b,
            "NarrowedRange",
            "  <!-- {} in [{:.4f}, {:.4f}] rad keeps it apart -->".format(*narrowed[(a, b)]),
        )
        for a, b in sorted(narrowed)
    ]
    rows += [
        (a, b, "Always", f"  <!-- bodies {', '.join('/'.join(p) for p in always[(a, b)])} -->")
        for a, b in sorted(always)
    ]
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- Generated by ikq-export-model from {source}; do not edit. -->",
        f"<!-- Never: {ACM_SAMPLES} sampled configurations never brought the pair within "
        f"{ACM_NEVER_CLOSE_M} m on MuJoCo's geometry. NeverTouch: its capsules are inside the "
        f"{default_buffer_m()} m buffer at the start pose, and MuJoCo's geometry never came within "
        f"{ACM_NEVER_TOUCH_M} m. -->",
        *(
            [
                "<!-- NarrowedRange: the pair touches, its capsules are inside the buffer at a "
                "task pose, and the corrector's model narrows one joint between the two links to "
                f"where MuJoCo's geometry keeps them {default_buffer_m()} m apart ({NARROW_GRID} "
                f"points, each against {NARROW_OTHER_GRID} of every other joint between). -->"
            ]
            if narrowed
            else []
        ),
        *(
            [
                f"<!-- Always: the pair is within {ACM_ALWAYS_TOUCH_M} m in every one of the "
                f"{ACM_SAMPLES} samples on MuJoCo's geometry (parts in contact by "
                "construction); not checked, and the task excludes those bodies' contacts "
                "(scene JSON contact_excludes). -->"
            ]
            if always
            else []
        ),
        f'<robot name="{arm.model_name}">',
        *(
            f'  <disable_collisions link1="{a}" link2="{b}" reason="{r}"/>{c}'
            for a, b, r, c in rows
        ),
        "</robot>",
        "",
    ]
    return "\n".join(lines)


def write_urdf(
    arm, joints, base_p, base_q, eef_p, eef_q, capsules, source=ROBOSUITE_SOURCE, tool=True
) -> str:
    """The chain (`arm`'s `links` and `model_name`) with its capsules; with `tool`, the eef's
    last capsule is the held tool (TOOL_SHAPE)."""
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- Generated by ikq-export-model from {source}; do not edit. -->",
        f'<robot name="{arm.model_name}">',
        '  <link name="world"/>',
    ]
    for link in arm.links:
        lines.append(f'  <link name="{link}">')
        shapes = capsules.get(link, [])
        for k, (a, b, r) in enumerate(shapes):
            # the peg, appended last to the eef's capsules (fit_capsules), is the held tool
            held = tool and link == "eef" and k == len(shapes) - 1
            lines += capsule_xml(a, b, r, name=TOOL_SHAPE if held else None)
        lines.append("  </link>")
    lines += [
        '  <joint name="world_to_base" type="fixed">',
        f'    <parent link="world"/>\n    <child link="{arm.links[0]}"/>',
        f'    <origin xyz="{vec(base_p)}" rpy="{vec(quat_to_rpy(base_q))}"/>',
        "  </joint>",
    ]
    for j in joints:
        kind = "revolute" if j["limited"] else "continuous"
        lines += [
            f'  <joint name="{j["name"]}" type="{kind}">',
            f'    <parent link="{j["parent"]}"/>\n    <child link="{j["child"]}"/>',
            f'    <origin xyz="{vec(j["xyz"])}" rpy="{vec(j["rpy"])}"/>',
            f'    <axis xyz="{vec(j["axis"])}"/>',
            f'    <limit lower="{fmt(j["lower"])}" upper="{fmt(j["upper"])}" '
            f'effort="30" velocity="{fmt(j["velocity"])}"/>',
            "  </joint>",
        ]
    lines += [
        f'  <joint name="{arm.links[-2]}_to_eef" type="fixed">',
        f'    <parent link="{arm.links[-2]}"/>\n    <child link="eef"/>',
        f'    <origin xyz="{vec(eef_p)}" rpy="{vec(quat_to_rpy(eef_q))}"/>',
        "  </joint>",
        "</robot>",
        "",
    ]
    return "\n".join(lines)


def capsule_xml(a, b, r, name: str | None = None) -> list[str]:
    """URDF capsule: along the local z axis, centred at the origin; `length` is the segment;
    `name`, the collision's (TOOL_SHAPE for the held tool)."""
    a, b = np.asarray(a), np.asarray(b)
    length = float(np.linalg.norm(b - a))
    z = (b - a) / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    # rotation taking +z to the axis
    v = np.cross([0.0, 0.0, 1.0], z)
    s, c = np.linalg.norm(v), float(z[2])
    if s < 1e-12:
        rot = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        k = v / s
        kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        rot = np.eye(3) + s * kx + (1 - c) * kx @ kx
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, rot.reshape(-1))
    mid = 0.5 * (a + b)
    return [
        "    <collision>" if name is None else f'    <collision name="{name}">',
        f'      <origin xyz="{vec(mid)}" rpy="{vec(quat_to_rpy(q))}"/>',
        f'      <geometry><capsule radius="{fmt(r)}" length="{fmt(length)}"/></geometry>',
        "    </collision>",
    ]


def resolve_arm(name: str, gripper: str | None = None) -> task_model.Arm:
    """A hand-written task arm by its name, else robosuite's arm of that class (any case)
    derived from its MJCF with `gripper` (default its own); a ValueError names the known ones."""
    from ikq_sim import robosuite_arms

    if name.lower() in task_model.ARMS and gripper is None:
        return task_model.ARMS[name.lower()]
    return robosuite_arms.derive(name, gripper)
