"""Any single-arm robosuite robot as an arm of the task, read from robosuite's own MJCF.

`derive(robot_class)` reads the robot's chain (its hinge joints, the body each one moves, the
base they hang from) and its default gripper from robosuite's model files, and returns the
`task_model.Arm` the environment builds and the exporter fits, with nothing written by hand:

- links: the base and one per joint, named after their MJCF bodies, then "eef" (the gripper
  with the peg); a body without a joint of its own belongs to the link it is welded to;
- speeds: robosuite's MJCF carries none, so the corrector plans at the delta joint-position
  controller's reach (`task_model.CONTROLLER_REACH_RAD_S`, 1 rad/s), which the controller could
  not exceed anyway; an arm whose motors are slower must say so (`max_speed_rad_s`);
- the base-to-first-link contact excluded (they overlap at their joint and the base is welded
  to the world, so MuJoCo's parent-child filter does not apply);
- explicit peg-finger contact pairs where MuJoCo's parent-child filter would drop them;
- poses: the start and the three failsafe presets are found by `ikq-export-model` (the peg where
  the Kinova's is, collision-free) and kept in the exported model's scene file; `derive` reads
  them from there (`poses_from`), or takes robosuite's home pose while none are exported.

The hand-written arms (`task_model.KINOVA3`, `task_model.PANDA`) keep their own definitions:
their models, tables and tests were made with them.
"""

from __future__ import annotations

import functools
import json
from dataclasses import replace
from pathlib import Path

from ikq_sim import task_model


class ArmError(ValueError):
    """A robot robosuite does not have, or one whose MJCF is not a serial chain of hinges."""


@functools.cache
def single_arm_classes() -> tuple[str, ...]:
    """robosuite's fixed-base single-arm robots (its robot registry, the arm's model loaded;
    once per process: the registry does not change)."""
    from robosuite.models import robots as models
    from robosuite.robots import ROBOT_CLASS_MAPPING

    out = []
    for name, cls in sorted(ROBOT_CLASS_MAPPING.items()):
        if cls.__name__ != "FixedBaseRobot" or not hasattr(models, name):
            continue
        model = getattr(models, name)()
        if model.arm_type == "single":
            out.append(name)
    return tuple(out)


def task_name(robot_class: str) -> str:
    """The task's name of a robosuite robot class: its lower-case name ("IIWA" -> "iiwa")."""
    return robot_class.lower()


def robot_class_of(name: str) -> str:
    """The robosuite class of a task name or a class name, case-insensitive; an ArmError lists
    the ones robosuite has."""
    classes = single_arm_classes()
    for c in classes:
        if name.lower() == c.lower():
            return c
    raise ArmError(f"robot {name!r} is not one of robosuite's single arms {list(classes)}")


def _strip(name: str, prefix: str) -> str:
    return name[len(prefix) :] if name.startswith(prefix) else name


def derive(
    robot_class: str,
    gripper: str | None = None,
    poses: dict | None = None,
    max_speed_rad_s: tuple[float, ...] | None = None,
) -> task_model.Arm:
    """The task arm of robosuite's `robot_class` with `gripper` (default: the robot's own) and
    `poses` ({"initial": q, "left": q, "center": q, "right": q}; default robosuite's home pose
    for each, until the exporter finds real ones)."""
    from robosuite.models import robots as models

    robot_class = robot_class_of(robot_class)
    model = getattr(models, robot_class)()
    prefix = task_model.ROBOT_PREFIX
    parent: dict[str, str | None] = {}
    joint_body: dict[str, str] = {}
    for body in model.worldbody.iter("body"):
        for child in body.findall("body"):
            parent[child.get("name")] = body.get("name")
        for joint in body.findall("joint"):
            joint_body[joint.get("name")] = body.get("name")
    joints = list(model.joints)
    for j in joints:
        element = model.worldbody.find(f".//joint[@name='{j}']")
        kind = element.get("type", "hinge") if element is not None else None
        if kind != "hinge":
            raise ArmError(f"{robot_class}: joint {_strip(j, prefix)} is {kind!r}, not a hinge")
    moved = [joint_body[j] for j in joints]
    if len(set(moved)) != len(moved):
        raise ArmError(f"{robot_class}: two joints move one body; the chain must be serial")
    for i in range(1, len(moved)):
        up = parent.get(moved[i])
        while up is not None and up != moved[i - 1]:
            up = parent.get(up)
        if up is None:
            raise ArmError(
                f"{robot_class}: joint {_strip(joints[i], prefix)} does not hang from "
                f"joint {_strip(joints[i - 1], prefix)}; the chain must be serial"
            )
    base = parent.get(moved[0])
    if base is None:
        raise ArmError(f"{robot_class}: its first joint's body has no parent to be the base")
    bodies = tuple(_strip(b, prefix) for b in (base, *moved))
    n = len(joints)
    home = tuple(float(x) for x in model.init_qpos)
    poses = poses or {}
    speeds = max_speed_rad_s or (task_model.CONTROLLER_REACH_RAD_S,) * n
    if len(speeds) != n:
        raise ArmError(f"{robot_class}: max_speed_rad_s needs {n} values, got {len(speeds)}")
    gripper = gripper or model.default_gripper["right"]
    return task_model.Arm(
        name=task_name(robot_class),
        robot=robot_class,
        gripper=gripper,
        joints=tuple(_strip(j, prefix) for j in joints),
        bodies=bodies,
        links=(*bodies, "eef"),
        max_speed_rad_s=tuple(float(v) for v in speeds),
        initial_q_rad=tuple(poses.get("initial", home)),
        failsafe_q_rad={k: tuple(poses.get(k, home)) for k in ("left", "center", "right")},
        contact_excludes=((bodies[0], bodies[1]),),
        peg_finger_pairs=peg_finger_contacts_filtered(gripper),
        split_axis="auto",
    )


def peg_finger_contacts_filtered(gripper: str) -> bool:
    """Whether MuJoCo's parent-child filter drops contacts between the peg (on the gripper's
    eef body) and a finger pad: a pad geom whose jointed body hangs directly from the body
    group the eef is welded into (the Panda's pads do, the Robotiq's hang from knuckles)."""
    from robosuite.models import grippers

    if not hasattr(grippers, gripper):
        raise ArmError(f"gripper {gripper!r} is not one of robosuite's grippers")
    model = getattr(grippers, gripper)(idn="0_right")
    parent, jointed, geom_body = {}, set(), {}
    for body in model.worldbody.iter("body"):
        if body.findall("joint"):
            jointed.add(body.get("name"))
        for child in body.findall("body"):
            parent[child.get("name")] = body.get("name")
        for geom in body.findall("geom"):
            if geom.get("name"):
                geom_body[geom.get("name")] = body.get("name")

    def weld_root(b):  # the jointed body (or the gripper's root) that b is welded to
        while b not in jointed and parent.get(b) is not None:
            b = parent[b]
        return b

    eef = weld_root(task_model.EEF_BODY)
    geoms = model.important_geoms
    pads = ("left_fingerpad", "right_fingerpad")
    fingers = {g for side in pads for g in geoms.get(side, [])}
    for g in fingers:
        b = weld_root(geom_body.get(g, ""))
        if b == eef or (b in jointed and weld_root(parent.get(b, "")) == eef):
            return True
    return False


def poses_from(scene_json: Path) -> dict:
    """The start and failsafe poses an exported model carries ({"initial": q, "left": ...})."""
    doc = json.loads(scene_json.read_text())
    return {"initial": tuple(doc["home_rad"]), **doc["failsafe"]["presets_rad"]}


@functools.cache
def exported(name: str, models_dir: Path) -> task_model.Arm | None:
    """The arm `name` as the exported model in `models_dir/<name>/` describes it (its robosuite
    robot and gripper, its poses), or None when there is no such model; read once per process
    (every parse of a scenario and every env asks)."""
    scene = models_dir / name / f"{name}_peg.scene.json"
    if not scene.is_file():
        return None
    doc = json.loads(scene.read_text())
    source = doc.get("source", {})
    arm = derive(source["robot"], source["gripper"], poses_from(scene))
    # bodies in contact by construction (the exporter's "Always" pairs), by MuJoCo name
    built_in = tuple(tuple(pair) for pair in doc.get("contact_excludes", ()))
    return replace(arm, name=name, contact_excludes=arm.contact_excludes + built_in)
