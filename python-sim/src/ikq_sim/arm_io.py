"""How the corrected loop reads and drives the arm of an env: the small adapter that puts any
gymnasium env behind the corrector (`ikq_sim.SafetyWrapper`, `ikq_sim.corrected`).

An adapter gives the loop what a real robot has and nothing of the simulator's geometry:

- `robot`: the corrector's model of the arm, a shipped name ("panda") or a model directory;
- `q()`, `qd()`: the measured joint positions (rad) and velocities (rad/s);
- `step_rad(action, q)`: the joint step (rad) the policy's action asks for from `q`; the
  proposal is q + that step, clipped to ±`action_clip_rad`; or, for a policy that speaks
  poses, `eef_target(action, q)`: the end-effector pose it asks for (an
  `ikq_sim.correction.EefTarget`), whose inverse kinematics the corrector solves;
- `command(arm_unit, action)`: the env's action that moves the joint position controller's
  set-point by `arm_unit · setpoint_limit_rad` (per joint, `arm_unit` in [-1, 1]), the rest of
  the policy's `action` (a gripper) kept;
- `setpoint_limit_rad`: how far one unit of action moves the set-point;
- `overrides`: the corrector parameters that describe the env's controller (its control step,
  gains and set-point limit), so the corrector plans the motion this controller makes;
- `tool`: whether the arm holds the model's tool (the reach task's peg; `ikinqp.Corrector`'s
  `tool`).

Three ship: `ReachArm` (the reach task, `ReachGymEnv`), `RobosuiteArm` (any robosuite
single-arm env, e.g. stock `Lift` through `robosuite.wrappers.GymWrapper`, under robosuite's
delta `JOINT_POSITION` controller) and `TaskSpaceArm` (the same env, driven by a policy that
speaks robosuite's `OSC_POSE` deltas: end-effector position and axis-angle steps, sent to the
corrector as pose proposals, whose inverse kinematics it solves inside its QP).
`mujoco_obstacles` turns MuJoCo geoms into corrector obstacles, for the env's own fixtures or
boxes a user adds.
"""

from __future__ import annotations

import numpy as np

from ikq_sim import task_model

# Largest distance (m) between the corrector's end effector and MuJoCo's at the env's reset for
# the model to count as this env's arm: the same base, the same chain.
MODEL_MATCH_TOL_M = 1e-6


class ReachArm:
    """The reach task's arm (`ReachGymEnv`, or a wrapper of one): the step is the paper's, the
    action's joint part (rad), and the gripper stays closed on the peg."""

    setpoint_limit_rad = task_model.ACTION_SCALE_RAD
    overrides: dict = {}  # the shipped models carry the task's controller
    tool = True  # the peg

    def __init__(self, env):
        self.task = env.task if hasattr(env, "task") else env.unwrapped.task
        self.robot = self.task.arm.name

    def q(self) -> np.ndarray:
        return self.task.arm_q()

    def qd(self) -> np.ndarray:
        return self.task.arm_qd()

    def step_rad(self, action, q: np.ndarray) -> np.ndarray:
        return np.asarray(action)[: len(q)]

    def command(self, arm_unit: np.ndarray, action=None) -> np.ndarray:
        return np.r_[arm_unit, 1.0]


class RobosuiteArm:
    """The first robot of a robosuite env (`robosuite.make(...)`, or `GymWrapper` of one) under
    robosuite's `JOINT_POSITION` controller with delta input: the step is where the action
    moves the set-point, output_max · clip(action, -1, 1). `model`: the corrector model of
    this arm (default: the robot's name in lower case, "panda" for robosuite's "Panda"). The
    model must be this env's arm: its end effector is checked against MuJoCo's at the env's
    current state, within MODEL_MATCH_TOL_M. The arm holds no tool (the model's peg is left
    out). Refused with a TypeError or ValueError naming what does not fit: another controller,
    interpolation, another joint count, another base."""

    tool = False

    def __init__(self, env, model: str | None = None):
        import ikinqp

        rs = getattr(env, "unwrapped", env)
        if not hasattr(rs, "robots") or not hasattr(rs, "sim"):
            raise TypeError(f"RobosuiteArm needs a robosuite env, got {type(rs).__name__}")
        self.env = rs
        self.arm = rs.robots[0]
        self.controller = self.arm.part_controllers["right"]
        kind = type(self.controller).__name__
        if kind != "JointPositionController" or self.controller.input_type != "delta":
            raise TypeError(
                f"controller: RobosuiteArm drives robosuite's delta JOINT_POSITION controller, "
                f"this env's arm has {kind} ({getattr(self.controller, 'input_type', '?')} input)"
            )
        if self.controller.interpolator is not None:
            raise ValueError("controller.interpolation: must be None (the corrector plans steps)")
        self.qpos = np.asarray(self.arm._ref_joint_pos_indexes)
        self.qvel = np.asarray(self.arm._ref_joint_vel_indexes)
        self.robot = model or self.arm.name.lower()
        self.core = ikinqp.Corrector(self.robot, tool=False)
        if self.core.dof != len(self.qpos):
            raise ValueError(
                f"model: {self.robot!r} has {self.core.dof} joints, the env's arm {len(self.qpos)}"
            )
        kp = np.asarray(self.controller.kp, dtype=float)
        damping = np.asarray(self.controller.kd, dtype=float) / (2.0 * np.sqrt(kp))
        limit = np.asarray(self.controller.output_max, dtype=float) / np.asarray(
            self.controller.input_max, dtype=float
        )
        for name, v in (("kp", kp), ("damping ratio", damping), ("output_max", limit)):
            if np.ptp(v) > 1e-12:
                raise ValueError(f"controller.{name}: one value for every joint, got {v}")
        self.setpoint_limit_rad = float(limit[0])
        self.overrides = {
            "dt_s": 1.0 / rs.control_freq,
            "controller_kp": float(kp[0]),
            "controller_damping_ratio": float(damping[0]),
            "setpoint_limit_rad": self.setpoint_limit_rad,
        }
        self.check_model()

    def check_model(self) -> None:
        """The corrector's end effector where MuJoCo has it, at the env's state now."""
        import mujoco

        m, d = self.env.sim.model._model, self.env.sim.data._data
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, task_model.EEF_BODY)
        if body < 0:
            raise ValueError(f"model: the env has no body {task_model.EEF_BODY!r}")
        position, _ = self.core.eef_pose(self.q())
        off = float(np.linalg.norm(position - d.xpos[body]))
        if off > MODEL_MATCH_TOL_M:
            raise ValueError(
                f"model: {self.robot!r} puts the end effector {off:.4g} m from where this env "
                f"has it (another base or chain; at most {MODEL_MATCH_TOL_M} m)"
            )

    def q(self) -> np.ndarray:
        return self.env.sim.data.qpos[self.qpos].copy()

    def qd(self) -> np.ndarray:
        return self.env.sim.data.qvel[self.qvel].copy()

    def step_rad(self, action, q: np.ndarray) -> np.ndarray:
        return self.setpoint_limit_rad * np.clip(np.asarray(action, dtype=float)[: len(q)], -1, 1)

    def command(self, arm_unit: np.ndarray, action=None) -> np.ndarray:
        rest = np.zeros(0) if action is None else np.asarray(action, dtype=float)[len(arm_unit) :]
        return np.r_[arm_unit, rest]


def mujoco_obstacles(model, data, geoms) -> list[dict]:
    """MuJoCo geoms (names or ids) as corrector obstacles at their pose now, in the corrector's
    JSON form: a box as a box, a capsule as a capsule, a sphere as a capsule of no length, a
    cylinder as the capsule that encloses it (its axis, its radius). Other types are refused
    naming the geom. `model`, `data`: `mujoco.MjModel` / `MjData` (robosuite's `sim.model._model`
    and `sim.data._data`)."""
    import mujoco

    out = []
    for g in geoms:
        gid = g if isinstance(g, int) else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        if gid < 0 or gid >= model.ngeom:
            raise ValueError(f"geom {g!r}: not in the model")
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, gid) or f"geom{gid}"
        center = data.geom_xpos[gid].copy()
        rot = data.geom_xmat[gid].reshape(3, 3)
        size = model.geom_size[gid]
        kind = model.geom_type[gid]
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, data.geom_xmat[gid])
            out.append(
                {
                    "id": name,
                    "kind": "box",
                    "center_m": center.tolist(),
                    "half_extents_m": size[:3].tolist(),
                    "quat_wxyz": (quat / np.linalg.norm(quat)).tolist(),
                }
            )
            continue
        if kind in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
            half = rot[:, 2] * size[1]
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            half = np.zeros(3)
        else:
            raise ValueError(
                f"geom {name!r}: type {kind} is not a box, capsule, cylinder or sphere"
            )
        out.append(
            {
                "id": name,
                "kind": "capsule",
                "a_m": (center - half).tolist(),
                "b_m": (center + half).tolist(),
                "radius_m": float(size[0]),
            }
        )
    return out


# robosuite's OSC_POSE defaults (controllers/config/default/parts/osc_pose.json): one unit of
# action moves the end effector's goal this far (m, then rad about each axis).
OSC_POSE_OUTPUT_MAX = (0.05, 0.05, 0.05, 0.5, 0.5, 0.5)


def rotation_vector(r: np.ndarray) -> np.ndarray:
    """The axis-angle vector of rotation matrix `r` (rad)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(r).as_rotvec()


class TaskSpaceArm(RobosuiteArm):
    """A robosuite arm under its delta JOINT_POSITION controller, proposed to by a policy that
    speaks `OSC_POSE` deltas (`action[:6]` in [-1, 1], scaled by `output_max`: a position step
    of the end effector in the robot's base frame and an axis-angle turn of its orientation, as
    robosuite's OSC applies them from the pose reached; the rest of the action is the
    gripper's). Each step's target pose goes to the corrector as the proposal itself
    (`eef_target`): the corrector solves the inverse kinematics inside its QP and certifies the
    motion as it does any proposal; its reply's `pose_error` says how far from the target the
    certified motion ends (a target out of reach, or behind an obstacle, gets the nearest)."""

    def __init__(self, env, model: str | None = None, output_max=OSC_POSE_OUTPUT_MAX):
        super().__init__(env, model)
        self.output_max = np.asarray(output_max, dtype=float)
        if self.output_max.shape != (6,) or not np.all(self.output_max > 0):
            raise ValueError(f"output_max: six positive scales, got {output_max}")
        origin = self.controller.origin_ori  # the base frame OSC_POSE's deltas are in
        self.world_from_base = np.asarray(origin, dtype=float).reshape(3, 3)

    def action_dim(self) -> int:
        """The policy's action: six task-space numbers, then the gripper's."""
        return 6 + (self.env.action_dim - len(self.qpos))

    def target_pose(self, action, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where `action` asks the end effector to be from `q` (world frame)."""
        from scipy.spatial.transform import Rotation

        step = self.output_max * np.clip(np.asarray(action, dtype=float)[:6], -1.0, 1.0)
        p, r = self.core.eef_pose(q)
        b = self.world_from_base
        turn = b @ Rotation.from_rotvec(step[3:]).as_matrix() @ b.T
        return p + b @ step[:3], turn @ r

    def eef_target(self, action, q: np.ndarray):
        """The proposal: the pose `action` asks for from `q`, in the corrector's world frame. A
        non-finite action gives a non-finite pose, which the corrector refuses (the arm holds)."""
        from ikq_sim.correction import EefTarget

        if not np.all(np.isfinite(np.asarray(action, dtype=float)[:6])):
            return EefTarget(position_m=[float("nan")] * 3, rotation_rad=[0.0] * 3)
        p, r = self.target_pose(action, q)
        return EefTarget(position_m=p.tolist(), rotation_rad=rotation_vector(r).tolist())

    def command(self, arm_unit: np.ndarray, action=None) -> np.ndarray:
        rest = np.zeros(0) if action is None else np.asarray(action, dtype=float)[6:]
        return np.r_[arm_unit, rest]
