"""Corrected motion of an arm exported from its own file (`ikq-export-model --mjcf/--urdf`),
measured by MuJoCo on the file's own geometry: the check that the model is the arm.

Each episode a seeded random policy picks a goal pose inside the model's joint ranges, a 10 cm
box stands where the end effector is half-way there (in joint space), clear of the arm at the
start and at the goal, and the policy proposes q0 + clip(goal - q0) every control step until
it is within 0.05 rad of the goal; the corrector (the exported model, the box its obstacle)
certifies the motion; the first certified point becomes
the arm's joints (kinematically: the point is where the arm is, as the velocity tracking model
says). MuJoCo then measures the closest distance between the arm's collision geoms and the
fixed bodies, the box (added to MuJoCo's model as a geom), and the arm's own pairs that the model
checks (those its SRDF does not disable); a held tool (`--tool`) is added to MuJoCo's model as
the exporter added it, and measured with the eef. No
dynamics: this checks the model's kinematics and geometry against the file, not a controller."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from ikq_sim.env.metrics import geom_distance
from ikq_sim.export import any_arm

MEASURE_FAR_M = 0.5  # distances beyond this are not resolved (far is far)


@dataclass
class Outcome:
    episodes: int
    steps: int
    collisions: int  # episodes in which MuJoCo found the arm touching something
    closest_m: float  # MuJoCo's closest over every step of every episode
    closest_pair: str
    statuses: dict  # corrector reply status -> count
    goals_reached: int  # episodes whose arm got within 0.05 rad of its goal (largest joint)
    shaped: int = 0  # replies that a limit shaped (corrected_steps > 0): the box or the arm


BOX_HALF_M = 0.05
CLEAR_M = 0.05  # the box keeps this far from the arm at the start and at the goal (the model)
TRIES = 1000


def episode_setup(corrector, chain: any_arm.Chain, q_home, lo, hi, rng) -> tuple[np.ndarray, dict]:
    """A goal pose and a 10 cm box in the way to it: where the eef is half-way there in joint
    space, the box CLEAR_M or more from the arm at the start and at the goal (the corrector's
    own clearance, also of the arm from itself at the goal)."""
    for _ in range(TRIES):
        goal = rng.uniform(lo, hi)
        chain.set_q(0.5 * (q_home + goal))
        box = {
            "id": "box",
            "center_m": chain.frame(len(chain.links) - 1)[0].tolist(),
            "half_extents_m": [BOX_HALF_M] * 3,
        }
        if min(corrector.clearance(q, [box])[0] for q in (q_home, goal)) >= CLEAR_M:
            return goal, box
    raise RuntimeError(f"no goal with a box in its way clear of the arm in {TRIES} tries")


def with_box(file: Path, urdf: bool, box: dict, tip: str, tool=None) -> mujoco.MjModel:
    """The file's model with `box` as a world geom named "box" (for measuring only), and the
    exported model's held tool (`any_arm.Tool`) below `tip` where it has one."""
    spec, _ = any_arm.spec_of(file, urdf)
    if tool is not None:
        any_arm.add_tool(spec, tip, tool)
    g = spec.worldbody.add_geom()
    g.name, g.type = "box", mujoco.mjtGeom.mjGEOM_BOX
    g.size, g.pos = box["half_extents_m"], box["center_m"]
    return spec.compile()


def model_ranges(model_dir: Path, margin_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """The joint ranges of the exported model (narrowed where its SRDF says), less the margin
    the corrector keeps from them; a continuous joint's is [-pi, pi]."""
    import xml.etree.ElementTree as ET

    urdf = ET.parse(next(model_dir.glob("*.urdf"))).getroot()
    ranges = []
    for joint in urdf.iter("joint"):
        if joint.get("type") == "revolute":
            limit = joint.find("limit")
            ranges.append(
                (float(limit.get("lower")) + margin_rad, float(limit.get("upper")) - margin_rad)
            )
        elif joint.get("type") == "continuous":
            ranges.append((-math.pi, math.pi))
    lo, hi = np.array(ranges).T
    return lo, hi


def checked_self_pairs(model_dir: Path, links: list[str]) -> list[tuple[int, int]]:
    """The link pairs (indices) the model checks: every pair its SRDF does not disable."""
    import xml.etree.ElementTree as ET

    srdf = ET.parse(next(model_dir.glob("*.srdf"))).getroot()
    off = {frozenset((e.get("link1"), e.get("link2"))) for e in srdf.iter("disable_collisions")}
    n = len(links)
    return [
        (i, j)
        for i in range(n)
        for j in range(i + 1, n)
        if frozenset((links[i], links[j])) not in off
    ]


def run(
    model_dir: Path,
    file: Path,
    base: str,
    tip: str,
    urdf: bool = False,
    episodes: int = 3,
    steps: int = 200,
    seed: int = 0,
) -> Outcome:
    """`episodes` corrected episodes of at most `steps` control steps each (module docs)."""
    import ikinqp

    corrector = ikinqp.Corrector(str(model_dir))
    params = corrector.params()
    clip = params["action_clip_rad"]
    scene = json.loads(next(model_dir.glob("*.scene.json")).read_text())
    q_home = np.asarray(scene["home_rad"])
    lo, hi = model_ranges(model_dir, params["joint_limit_margin_rad"])
    rng = np.random.default_rng(seed)
    held = scene.get("tool")
    tool = held and any_arm.Tool(tuple(held["a_m"]), tuple(held["b_m"]), held["radius_m"])
    far = {"center_m": [0.0, 0.0, -10.0], "half_extents_m": [BOX_HALF_M] * 3}
    m = with_box(file, urdf, far, tip, tool)
    chain = any_arm.read_chain(m, base, tip)
    box_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "box")
    geoms = chain.geoms_of_links()
    arm_geoms = {g for gs in geoms.values() for g in gs}
    fixed = [g for g in range(m.ngeom) if any_arm.collides(m, g) and g not in arm_geoms]
    pairs = [(a, b) for gs in geoms.values() for a in gs for b in fixed]
    for i, j in checked_self_pairs(model_dir, chain.links):
        pairs += [(a, b) for a in geoms[i] for b in geoms[j]]
    fromto = np.zeros(6)
    name = lambda g: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"  # noqa: E731
    out = Outcome(episodes, 0, 0, math.inf, "", {}, 0)
    for _ in range(episodes):
        goal, box = episode_setup(corrector, chain, q_home, lo, hi, rng)
        m.geom_pos[box_geom] = box["center_m"]  # MuJoCo measures the same box
        q, qd, touched = q_home.copy(), np.zeros_like(q_home), False
        for _ in range(steps):
            if np.abs(goal - q).max() < 0.05:
                out.goals_reached += 1
                break
            reply = corrector.correct(q, qd, q + np.clip(goal - q, -clip, clip), obstacles=[box])
            out.statuses[reply.status] = out.statuses.get(reply.status, 0) + 1
            out.shaped += reply.corrected_steps > 0
            points = np.asarray(reply.q_rad)
            if len(points) > 1:  # else nothing is certified beyond the start: hold
                q, qd = points[1], np.asarray(reply.qd_rad_s)[1]
            else:
                qd = np.zeros_like(q)
            chain.d.qpos[:] = m.qpos0
            chain.set_q(q)
            out.steps += 1
            for a, b in pairs:
                dist = geom_distance(m, chain.d, a, b, MEASURE_FAR_M, fromto)
                if dist < out.closest_m:
                    out.closest_m, out.closest_pair = dist, f"{name(a)}|{name(b)}"
                touched |= dist <= 0.0
        out.collisions += touched
    return out
