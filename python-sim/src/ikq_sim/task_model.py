"""The robot in its task: one definition shared by the environment and the model exporter.

Everything that both the simulator scene and the corrector's robot model must agree on lives
here: the arms (`Arm`: the Kinova Gen3 and the Franka Panda, each with its gripper), the held
peg, where the base is mounted, the table, the joint-position controller and the joint limits
the corrector plans with. World frame is the
simulator's world frame; metres, radians, seconds.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROBOT_PREFIX = "robot0_"
GRIPPER_PREFIX = "gripper0_right_"
DEFAULT_ARM = "kinova3"


def obs_dim(joints: int) -> int:
    """The policy's observation of an arm with `joints` joints: joint positions and velocities,
    end-effector, peg tip and goal positions, goal - peg tip, peg grasped."""
    return 2 * joints + 13


def action_dim(joints: int) -> int:
    """The policy's action: one joint-position delta per joint and the gripper, each in
    [-1, 1]."""
    return joints + 1


# ... of the 7-joint arms (the Kinova, the Panda: their trained policies): 27 and 8
OBS_DIM = obs_dim(7)
ACTION_DIM = action_dim(7)
EEF_BODY = GRIPPER_PREFIX + "eef"  # the gripper's end-effector frame (robosuite names it so)


@dataclass(frozen=True)
class Arm:
    """One robosuite arm in the task: what the environment builds and the exporter reads.

    `links` names the corrector model's links (the base, one per joint, then "eef": the gripper
    with the peg); `bodies` are the MJCF bodies of the base and of each joint's link, in chain
    order, without the robot prefix."""

    name: str  # the task's name for it: scenario files' `robot`, the model directory
    robot: str  # robosuite's robot class
    gripper: str  # robosuite's gripper class
    joints: tuple[str, ...]
    bodies: tuple[str, ...]
    links: tuple[str, ...]
    # The manufacturer's maximum joint speeds (rad/s).
    max_speed_rad_s: tuple[float, ...]
    # Start pose: the peg over the left end of the table, pointing down; the target is at the
    # other end.
    initial_q_rad: tuple[float, ...]
    # Failsafe poses high above the left / centre / right third of the table.
    failsafe_q_rad: dict
    # Body pairs (without the prefix) MuJoCo must not collide: they overlap by construction at
    # their shared joint, and MuJoCo's parent-child filter does not apply because the base is
    # welded to the world.
    contact_excludes: tuple[tuple[str, str], ...]
    # The peg hangs from the hand's rigid body; where the fingers are that body's direct
    # children (the Panda), MuJoCo's parent-child filter drops every finger-peg contact, so the
    # fingers would close through the peg and never grasp it. Then the task adds explicit
    # contact pairs between the peg and each finger geom (`add_peg_finger_pairs`).
    peg_finger_pairs: bool = False
    # Links whose collision geometry two capsules enclose far tighter than one, split across
    # this axis of the link frame (the rest get one capsule each; the gripper always gets two);
    # "auto": every link where two capsules enclose less than AUTO_SPLIT_VOLUME_RATIO of one,
    # across the axis with the least (`ikq_sim.export.robot_model.link_capsules`).
    split_axis: dict | str = field(default_factory=dict)
    # Joint ranges the corrector's model narrows below MuJoCo's: {joint: (lower, upper)} in rad,
    # None keeping MuJoCo's.
    model_limits_rad: dict = field(default_factory=dict)

    @property
    def obs_dim(self) -> int:
        return obs_dim(len(self.joints))

    @property
    def action_dim(self) -> int:
        return action_dim(len(self.joints))

    @property
    def model_name(self) -> str:
        """The corrector model's file stem (`<name>_peg.urdf`, ...)."""
        return f"{self.name}_peg"

    @property
    def velocity_limits_rad_s(self) -> tuple[float, ...]:
        """The speeds the corrector plans with: the arm's own, capped by what the delta
        joint-position controller can command per step."""
        return tuple(min(v, CONTROLLER_REACH_RAD_S) for v in self.max_speed_rad_s)

    def body_names(self) -> list[str]:
        return [ROBOT_PREFIX + b for b in self.bodies]


def _kinova_failsafe(q1: float) -> tuple[float, ...]:
    return (q1, 0.3, 0.0, 1.6, 0.0, 1.242, -math.pi / 2)


KINOVA3 = Arm(
    name="kinova3",
    robot="Kinova3",
    gripper="Robotiq85Gripper",
    joints=tuple(f"Actuator{i}" for i in range(1, 8)),
    bodies=(
        "fixed_base_link",
        "shoulder_link",
        "HalfArm1_Link",
        "HalfArm2_Link",
        "forearm_link",
        "SphericalWrist1_Link",
        "SphericalWrist2_Link",
        "Bracelet_Link",
    ),
    links=(
        "base",
        "shoulder",
        "half_arm_1",
        "half_arm_2",
        "forearm",
        "wrist_1",
        "wrist_2",
        "bracelet",
        "eef",
    ),
    # Kinova Gen3 User Guide: 1.39 rad/s joints 1-4, 1.22 rad/s joints 5-7.
    max_speed_rad_s=(1.39, 1.39, 1.39, 1.39, 1.22, 1.22, 1.22),
    initial_q_rad=(0.55, 0.3, 0.0, 1.8, 0.0, 1.042, -math.pi / 2),
    failsafe_q_rad={
        "left": _kinova_failsafe(-0.9),
        "center": _kinova_failsafe(0.0),
        "right": _kinova_failsafe(0.9),
    },
    contact_excludes=(("fixed_base_link", "shoulder_link"),),
    split_axis={"base": 2},  # the squat base
)

# Franka Emika Panda with its robosuite gripper. The start and failsafe poses put the eef frame
# where the Kinova's is (`python -m ikq_sim.export.arm_poses` solves for them on MuJoCo's
# models; python-sim/tests/test_arms.py checks they still do). Its joint 1 turns the other way:
# the start is at q1 = -0.61 where the Kinova's is at +0.55.
PANDA = Arm(
    name="panda",
    robot="Panda",
    gripper="PandaGripper",
    joints=tuple(f"joint{i}" for i in range(1, 8)),
    bodies=tuple(f"link{i}" for i in range(8)),
    links=(*(f"link{i}" for i in range(8)), "eef"),
    # Franka's datasheet: 2.175 rad/s joints 1-4, 2.61 rad/s joints 5-7.
    max_speed_rad_s=(2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61),
    initial_q_rad=(-0.605114, -0.261977, -0.007982, -2.703094, -0.003223, 2.440711, 0.725535),
    failsafe_q_rad={
        "left": (0.847933, -0.295124, -0.006755, -2.562451, -0.002574, 2.266930, 0.729017),
        "center": (-0.051866, -0.295115, -0.006957, -2.562448, -0.002647, 2.266930, 0.729072),
        "right": (-0.951908, -0.295106, -0.006913, -2.562445, -0.002635, 2.266931, 0.729064),
    },
    contact_excludes=(("link0", "link1"),),
    peg_finger_pairs=True,
    # Each Panda link joins two joint housings at right angles: two capsules per link enclose
    # 6-44 % less volume than one (the axis with the least; link7, the flange, needs one).
    split_axis={
        "link0": 0,
        "link1": 2,
        "link2": 2,
        "link3": 1,
        "link4": 2,
        "link5": 2,
        "link6": 0,
    },
    # Below q6 = 0.68 rad the folded wrist drives link7 into link5 (MuJoCo's meshes; -5 cm at
    # the limit, -0.0175). From 1.08 up they stay 1.96-2.04 cm apart over every q7, while their
    # capsules overlap by up to 3 cm (scripts/panda_wrist.py), so the corrector plans inside
    # q6 >= 1.1
    # and that pair is not checked (export.robot_model.allowed_collisions). The task's poses
    # have q6 = 2.3-2.4.
    model_limits_rad={"joint6": (1.1, None)},
)

# The arms written by hand here; any other robosuite arm is derived from robosuite's MJCF
# (`ikq_sim.robosuite_arms`) once its model is exported into MODELS_DIR (`ikq_sim.arms` finds
# either by name).
ARMS = {a.name: a for a in (KINOVA3, PANDA)}

# Package data: the corrector crate's models directory (`services/ikinqp/models`, which
# `ikq-corrector` embeds), linked into the package and copied into its wheel.
MODELS_DIR = Path(__file__).resolve().parent / "models"


# Table: robosuite TableArena, top surface at z = TABLE_TOP_Z.
TABLE_FULL_SIZE_M = (0.8, 1.2, 0.05)
TABLE_OFFSET_M = (0.0, 0.0, 0.8)
TABLE_TOP_Z_M = TABLE_OFFSET_M[2]

# The held peg: a capsule welded to the gripper's eef body (local z points out of the gripper,
# towards the table when the arm reaches down), passing between the finger pads.
PEG_NAME = "peg"
PEG_RADIUS_M = 0.012
PEG_FROM_LOCAL_M = (0.0, 0.0, -0.03)  # capsule segment start, eef frame (between the pads)
PEG_TO_LOCAL_M = (0.0, 0.0, 0.09)  # capsule segment end, eef frame
PEG_RGBA = (0.2, 0.4, 0.9, 1.0)


def peg_tip_local_m() -> np.ndarray:
    """The peg's far tip in the eef frame (segment end plus the radius along the axis)."""
    a, b = np.array(PEG_FROM_LOCAL_M), np.array(PEG_TO_LOCAL_M)
    axis = (b - a) / np.linalg.norm(b - a)
    return b + PEG_RADIUS_M * axis


# Joint-position controller (paper, Appendix A: Kp = 50, "Kd = 0.25"), read as robosuite's
# damping ratio: kd = 2 sqrt(kp) 0.25 = 3.5 (robosuite also takes an absolute kd, but kd = 0.25
# would be a ratio of 0.018, an arm that barely damps at all; docs/simulation.md says more).
CONTROL_FREQ_HZ = 20
CONTROL_DT_S = 1.0 / CONTROL_FREQ_HZ
KP = 50.0
DAMPING_RATIO = 0.25
# One action unit moves the joint set-point by this much per control step.
ACTION_SCALE_RAD = 0.05
# How the corrector plans for this controller by default (the robot model's `controller`
# block): with its exact one-step response ("pd"), keeping this much room for the arm's
# tracking error (python-sim/tests/test_tracking.py measures the error against MuJoCo).
TRACKING_MODEL = "pd"
TRACKING_MARGIN_M = 0.003


def controller_block() -> dict:
    """The controller facts the exported robot model carries (`ControllerSpec` in Rust)."""
    return {
        "control_dt_s": CONTROL_DT_S,
        "kp": KP,
        "damping_ratio": DAMPING_RATIO,
        "setpoint_limit_rad": ACTION_SCALE_RAD,
        "tracking_model": TRACKING_MODEL,
        "tracking_margin_m": TRACKING_MARGIN_M,
    }


CONTROLLER_REACH_RAD_S = ACTION_SCALE_RAD / CONTROL_DT_S
# Unlimited (continuous) joints get this symmetric range in the corrector's model, wide enough
# never to bind in an episode, finite so the QP stays bounded.
CONTINUOUS_RANGE_RAD = 2.0 * math.pi


def controller_config(robot: Arm, damping_ratio: float = DAMPING_RATIO) -> dict:
    """The composite controller config for the arm: delta joint positions, kp 50, the paper's
    damping ratio unless `damping_ratio` says otherwise (scripts/causes.py measures that)."""
    from robosuite.controllers import load_composite_controller_config

    cfg = load_composite_controller_config(controller="BASIC", robot=robot.robot)
    cfg["body_parts"] = {
        "right": {
            "type": "JOINT_POSITION",
            "input_max": 1,
            "input_min": -1,
            "output_max": ACTION_SCALE_RAD,
            "output_min": -ACTION_SCALE_RAD,
            "kp": KP,
            "damping_ratio": damping_ratio,
            "impedance_mode": "fixed",
            "kp_limits": [0, 300],
            "damping_ratio_limits": [0, 10],
            "qpos_limits": None,
            "interpolation": None,
            "ramp_ratio": 0.2,
            "input_type": "delta",
            "gripper": {"type": "GRIP"},
        }
    }
    return cfg


def attach_peg(gripper_model) -> None:
    """Weld the peg capsule to the gripper's eef body (in the gripper's own MJCF tree)."""
    eef = None
    for body in gripper_model.worldbody.iter("body"):
        if body.get("name") == EEF_BODY:
            eef = body
    if eef is None:
        raise RuntimeError(f"gripper model has no body {EEF_BODY!r}")
    fromto = " ".join(f"{v:.6g}" for v in (*PEG_FROM_LOCAL_M, *PEG_TO_LOCAL_M))
    ET.SubElement(
        eef,
        "geom",
        name=GRIPPER_PREFIX + PEG_NAME,
        type="capsule",
        fromto=fromto,
        size=f"{PEG_RADIUS_M:.6g}",
        rgba=" ".join(map(str, PEG_RGBA)),
        contype="1",
        conaffinity="1",
        group="0",
        density="300",
        friction="1 0.005 0.0001",
        solref="0.01 1",
    )


def add_peg_finger_pairs(world_model, gripper_model) -> None:
    """Explicit contact pairs between the peg and every finger geom of the gripper (see
    `Arm.peg_finger_pairs`), with the peg's own contact softness."""
    geoms = gripper_model.important_geoms
    fingers = {g for side in ("left_finger", "right_finger") for g in geoms.get(side, [])}
    fingers = fingers or {g for s in ("left_fingerpad", "right_fingerpad") for g in geoms[s]}
    for name in sorted(fingers):
        ET.SubElement(
            world_model.contact,
            "pair",
            geom1=peg_geom_name(),
            geom2=name,
            condim="4",
            friction="1 1 0.005 0.0001 0.0001",
            solref="0.01 1",
        )


def peg_geom_name() -> str:
    return GRIPPER_PREFIX + PEG_NAME


def enable_arm_self_collision(robot_model) -> None:
    """robosuite ships some arms' collision geoms with conaffinity 0 (the Kinova: no arm-arm
    contacts) or contype 0 (the IIWA): turn both on for every collision geom of the arm
    (robosuite's visual geoms are group 1), so MuJoCo reports every contact, self-collisions
    included. The gripper's geoms keep robosuite's settings."""
    for geom in robot_model.worldbody.iter("geom"):
        if geom.get("name", "").startswith(ROBOT_PREFIX) and geom.get("group", "0") != "1":
            geom.set("contype", "1")
            geom.set("conaffinity", "1")


def add_contact_excludes(world_model, robot: Arm) -> None:
    """MuJoCo `<exclude>`s for the arm's `contact_excludes`: the arm's bodies by their name in
    the arm (prefixed here), or any body by its full MuJoCo name (the robot's or the gripper's
    prefix already on it)."""

    def full(b: str) -> str:
        return b if b.startswith((ROBOT_PREFIX, GRIPPER_PREFIX)) else ROBOT_PREFIX + b

    for b1, b2 in robot.contact_excludes:
        ET.SubElement(world_model.contact, "exclude", body1=full(b1), body2=full(b2))
