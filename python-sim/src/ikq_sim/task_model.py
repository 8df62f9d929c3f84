"""The robot in its task: one definition shared by the environment and the model exporter.

Everything that both the simulator scene and the corrector's robot model must agree on lives
here: which arm and gripper, the held peg, where the base is mounted, the table, the
joint-position controller and the joint limits the corrector plans with. World frame is the
simulator's world frame; metres, radians, seconds.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

ROBOT = "Kinova3"
GRIPPER = "Robotiq85Gripper"
ROBOT_PREFIX = "robot0_"
GRIPPER_PREFIX = "gripper0_right_"

# The policy's interface: 27 observations (joint positions and velocities, end-effector, peg
# tip and goal positions, goal - peg tip, peg grasped), 8 actions (7 joint-position deltas and
# the gripper), each in [-1, 1].
OBS_DIM = 27
ACTION_DIM = 8

# Arm joints in chain order (MJCF names, without the robot prefix).
ARM_JOINTS = tuple(f"Actuator{i}" for i in range(1, 8))
# Arm link bodies in chain order: the base (fixed) then one body per joint.
ARM_BODIES = (
    "fixed_base_link",
    "shoulder_link",
    "HalfArm1_Link",
    "HalfArm2_Link",
    "forearm_link",
    "SphericalWrist1_Link",
    "SphericalWrist2_Link",
    "Bracelet_Link",
)
EEF_BODY = GRIPPER_PREFIX + "eef"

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


# Kinova Gen3 published maximum joint speeds (User Guide: 1.39 rad/s joints 1-4, 1.22 rad/s
# joints 5-7), capped by what the delta joint-position controller can command per step.
KINOVA_MAX_SPEED_RAD_S = (1.39, 1.39, 1.39, 1.39, 1.22, 1.22, 1.22)
CONTROLLER_REACH_RAD_S = ACTION_SCALE_RAD / CONTROL_DT_S
VELOCITY_LIMITS_RAD_S = tuple(min(v, CONTROLLER_REACH_RAD_S) for v in KINOVA_MAX_SPEED_RAD_S)
# Unlimited (continuous) joints get this symmetric range in the corrector's model, wide enough
# never to bind in an episode, finite so the QP stays bounded.
CONTINUOUS_RANGE_RAD = 2.0 * math.pi

# Start pose: the peg over the left end of the table; the target is at the other end.
INITIAL_Q_RAD = (0.55, 0.3, 0.0, 1.8, 0.0, 1.042, -math.pi / 2)


def controller_config(damping_ratio: float = DAMPING_RATIO) -> dict:
    """The composite controller config for the arm: delta joint positions, kp 50, the paper's
    damping ratio unless `damping_ratio` says otherwise (scripts/causes.py measures that)."""
    from robosuite.controllers import load_composite_controller_config

    cfg = load_composite_controller_config(controller="BASIC", robot=ROBOT)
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


def peg_geom_name() -> str:
    return GRIPPER_PREFIX + PEG_NAME


def enable_arm_self_collision(robot_model) -> None:
    """robosuite ships the arm's collision meshes with conaffinity 0 (no arm-arm contacts):
    turn them on so MuJoCo reports self-collisions."""
    for geom in robot_model.worldbody.iter("geom"):
        name = geom.get("name", "")
        if name.endswith("_collision") and geom.get("contype", "1") != "0":
            geom.set("conaffinity", "1")


# Body pairs MuJoCo must not collide: they overlap by construction at their shared joint, and
# MuJoCo's parent-child filter does not apply because the base is welded to the world.
CONTACT_EXCLUDES = ((ROBOT_PREFIX + "fixed_base_link", ROBOT_PREFIX + "shoulder_link"),)


def add_contact_excludes(world_model) -> None:
    for b1, b2 in CONTACT_EXCLUDES:
        ET.SubElement(world_model.contact, "exclude", body1=b1, body2=b2)


def arm_body_names() -> list[str]:
    return [ROBOT_PREFIX + b for b in ARM_BODIES]
