"""The reach task: an arm (the scenario's: Kinova3 + Robotiq85, or Panda + its gripper) holding a
peg carries it above a yellow target block.

A robosuite `ManipulationEnv`. Red box obstacles come from the scenario; they are static bodies,
preloaded in the model and parked far away until their `appear_at_step` (robosuite cannot add
bodies after load). Collisions are read from MuJoCo's contacts at every physics substep.
"""

from __future__ import annotations

import mujoco
import numpy as np
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.arenas import TableArena
from robosuite.models.objects import BoxObject, CapsuleObject
from robosuite.models.tasks import ManipulationTask

from ikq_sim import task_model
from ikq_sim.env.metrics import CollisionMonitor, SceneGeoms
from ikq_sim.env.scenario import Box, Scenario

PARKED_POS_M = np.array([0.0, 0.0, -5.0])  # where an obstacle waits before it appears
# perception's velocity is a mean over the last control step: it declares this many times a
# moving obstacle's acceleration bound to the corrector (`ReachEnv.obstacle_motion`)
MEASUREMENT_LAG_FACTOR = 2.0
R_MAX = 1.5  # R_reach + 0.5 R_y_align + R_close_gripper at best (1 + 0.5 + 0)
TERMINATE_FRACTION = 0.975
GRIPPER_OPEN_PENALTY = -100.0
# Success: the peg tip over the target's top face (xy within the face grown by this margin) and
# no higher than SUCCESS_MAX_HEIGHT_M above it (touching the top counts).
SUCCESS_XY_MARGIN_M = 0.01
SUCCESS_MAX_HEIGHT_M = 0.05
SUCCESS_MIN_DEPTH_M = 0.005


def closed_command(gripper) -> np.ndarray:
    """The gripper's fully closed command per actuator in [-1, 1], as its own `format_action`
    saturates it (Robotiq85: +1 for both; Panda: -1 and +1, its fingers close towards 0 from
    either side); its state is left as it was."""
    saved = gripper.current_action
    gripper.current_action = np.zeros(len(gripper.actuators))
    try:
        for _ in range(100):
            command = gripper.format_action(np.ones(gripper.dof))
        return np.asarray(command, dtype=float).copy()
    finally:
        gripper.current_action = saved


def reach_terms(tip_m, eef_m, goal_m) -> tuple[float, float]:
    """Appendix E's R_reach (peg tip to goal) and R_y_align (hand to goal in y), each in [0, 1]."""
    goal = np.asarray(goal_m)
    r_reach = 1.0 - np.tanh(10.0 * np.linalg.norm(np.asarray(tip_m) - goal))
    r_y = 1.0 - np.tanh(10.0 * abs(eef_m[1] - goal[1]))
    return float(r_reach), float(r_y)


class ReachPegEnv(ManipulationEnv):
    """robosuite environment for one scenario (target, obstacles, initial state)."""

    def __init__(
        self,
        scenario: Scenario,
        seed: int | None = None,
        damping_ratio: float = task_model.DAMPING_RATIO,
        arm: task_model.Arm | None = None,
        **kwargs,
    ):
        """`arm` is the scenario's robot unless given (the exporter builds an arm's task before
        its model exists)."""
        self.scenario = scenario
        self.arm = arm or scenario.arm
        self._np_random = np.random.default_rng(seed)
        self.monitor: CollisionMonitor | None = None
        self._closed_gripper_qpos: np.ndarray | None = None
        kwargs.setdefault("has_renderer", False)
        kwargs.setdefault("has_offscreen_renderer", False)
        kwargs.setdefault("use_camera_obs", False)
        super().__init__(
            robots=self.arm.robot,
            gripper_types=self.arm.gripper,
            controller_configs=task_model.controller_config(self.arm, damping_ratio),
            control_freq=task_model.CONTROL_FREQ_HZ,
            horizon=scenario.horizon_steps,
            ignore_done=False,
            hard_reset=False,
            initialization_noise=None,
            **kwargs,
        )

    # ---- model -------------------------------------------------------------------------------
    def _load_model(self):
        super()._load_model()
        robot = self.robots[0]
        robot.robot_model.set_base_xpos(
            robot.robot_model.base_xpos_offset["table"](task_model.TABLE_FULL_SIZE_M[0])
        )
        task_model.enable_arm_self_collision(robot.robot_model)
        task_model.attach_peg(robot.gripper["right"])
        arena = TableArena(
            table_full_size=task_model.TABLE_FULL_SIZE_M,
            table_offset=task_model.TABLE_OFFSET_M,
        )
        arena.set_origin([0, 0, 0])
        t = self.scenario.target
        self.target_obj = BoxObject(
            name="target", size=t.half_extents_m, rgba=[1.0, 0.85, 0.1, 1.0], joints=None
        )
        self.target_obj.get_obj().set("pos", " ".join(map(str, t.center_m)))
        self.target_obj.get_obj().set("quat", " ".join(map(str, t.quat_wxyz)))
        self.obstacle_objs = []
        for o in self.scenario.obstacles:
            style = {"name": f"obstacle_{o.id}", "rgba": [0.85, 0.1, 0.1, 1.0], "joints": None}
            if isinstance(o, Box):
                obj = BoxObject(size=o.half_extents_m, **style)
            else:
                obj = CapsuleObject(size=[o.radius_m, o.half_length_m], **style)
            obj.get_obj().set("pos", " ".join(map(str, PARKED_POS_M)))
            obj.get_obj().set("quat", " ".join(map(str, o.quat_wxyz)))
            self.obstacle_objs.append(obj)
        self.model = ManipulationTask(
            mujoco_arena=arena,
            mujoco_robots=[robot.robot_model],
            mujoco_objects=[self.target_obj, *self.obstacle_objs],
        )
        task_model.add_contact_excludes(self.model, self.arm)
        if self.arm.peg_finger_pairs:
            task_model.add_peg_finger_pairs(self.model, robot.gripper["right"])

    def _setup_references(self):
        super()._setup_references()
        m = self.mj_model
        self.scene_geoms = SceneGeoms.from_model(
            m,
            self.arm,
            obstacle_bodies=[o.root_body for o in self.obstacle_objs],
            target_body=self.target_obj.root_body,
        )
        self.obstacle_body_ids = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, o.root_body) for o in self.obstacle_objs
        ]
        self.peg_geom_id = mujoco.mj_name2id(
            m, mujoco.mjtObj.mjOBJ_GEOM, task_model.peg_geom_name()
        )
        self.eef_body_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, task_model.EEF_BODY)
        self.arm_qpos_idx = np.array(self.robots[0]._ref_joint_pos_indexes)
        self.arm_qvel_idx = np.array(self.robots[0]._ref_joint_vel_indexes)
        self.gripper_qpos_idx = np.array(self.robots[0]._ref_gripper_joint_pos_indexes["right"])
        self.monitor = CollisionMonitor(self.scene_geoms, self.arm_qvel_idx)

    # ---- episode -----------------------------------------------------------------------------
    def seed_episode(self, seed: int) -> None:
        """Re-seed the initial-state noise (call before reset for reproducible episodes)."""
        self._np_random = np.random.default_rng(seed)

    def _reset_internal(self):
        super()._reset_internal()
        q0 = np.asarray(self.scenario.initial_q_rad)
        noise = self._np_random.uniform(-1, 1, size=len(q0)) * self.scenario.noise_rad
        self.obstacle_centers_m = [self._draw_center(o) for o in self.scenario.obstacles]
        # this episode's jitter: every pose along a path moves with it
        self.obstacle_shifts_m = [
            c - np.asarray(o.center_m)
            for o, c in zip(self.scenario.obstacles, self.obstacle_centers_m, strict=True)
        ]
        d = self.mj_data
        m = self.mj_model
        if self._closed_gripper_qpos is None:  # once, before any obstacle leaves its park
            self._closed_gripper_qpos = self._settle_closed_gripper()
        d.qpos[self.arm_qpos_idx] = q0 + noise
        d.qvel[self.arm_qvel_idx] = 0.0
        for i, bid in enumerate(self.obstacle_body_ids):
            self._place_obstacle(i, bid, visible=self.scenario.obstacles[i].appear_at_step == 0)
        gripper = self.robots[0].gripper["right"]
        d.qpos[self.gripper_qpos_idx] = self._closed_gripper_qpos
        d.qvel[:] = 0.0
        gripper.current_action = closed_command(gripper)
        mujoco.mj_forward(m, d)
        self.sync_arm_controller()
        self.monitor.reset()

    def sync_arm_controller(self) -> None:
        """robosuite's arm controller caches the joint state it last read: after the reset moved
        the arm, it would take the first step's delta from robosuite's own initial pose (up to
        0.56 rad away here), and the arm lurched against its torque limits for that step (4.7x
        the motors' range, 2 cm off every plan). Re-read the state and hold where the arm is."""
        for controller in self.robots[0].part_controllers.values():
            controller.update(force=True)
            controller.update_initial_joints(controller.joint_pos)
            controller.reset_goal()

    def _settle_closed_gripper(self) -> np.ndarray:
        """Close the gripper on the peg once (arm frozen at the scenario's start, without noise)
        and remember the finger positions. It runs on scratch `MjData`, from the model's own
        state: the result is a function of the scenario alone, the same in every process and
        env instance, and the env's data (time, warm start) is left as the reset made it. (It
        used to run on the env's data at its first reset, inside robosuite's constructor, from
        that reset's unseeded start noise: fingers 1e-5 rad apart across processes, and every
        episode after them.)"""
        m = self.mj_model
        d = mujoco.MjData(m)
        arm_q = np.asarray(self.scenario.initial_q_rad, dtype=float)
        d.qpos[self.gripper_qpos_idx] = self.robots[0].gripper["right"].init_qpos
        act = self.robots[0]._ref_actuators_indexes_dict[self.robots[0].get_gripper_name("right")]
        lo, hi = m.actuator_ctrlrange[act].T
        # the controller's scaling of the closed command onto the actuators' range
        closed = 0.5 * (hi + lo) + 0.5 * (hi - lo) * closed_command(self.robots[0].gripper["right"])
        for _ in range(600):
            d.qpos[self.arm_qpos_idx] = arm_q
            d.qvel[self.arm_qvel_idx] = 0.0
            d.ctrl[act] = closed
            mujoco.mj_step(m, d)
        return d.qpos[self.gripper_qpos_idx].copy()

    def _draw_center(self, o) -> np.ndarray:
        """This episode's centre of obstacle `o`: the file's, moved on the table by its jitter
        (two draws per obstacle after the start noise, also when the jitter is 0)."""
        c = np.asarray(o.center_m, dtype=float).copy()
        c[:2] += self._np_random.uniform(-1, 1, size=2) * np.asarray(o.xy_jitter_m)
        return c

    def _place_obstacle(self, i: int, body_id: int, visible: bool) -> None:
        m = self.mj_model
        m.body_pos[body_id] = self.obstacle_centers_m[i] if visible else PARKED_POS_M

    def obstacle_now(self, i: int):
        """Obstacle i where its path has it now (the file's place; `obstacle_centers_m[i]` is
        where this episode put its centre)."""
        o = self.scenario.obstacles[i]
        return o.at(self.sim.data.time / self.control_timestep) if o.moves else o

    def obstacle_motion(self, i: int) -> dict:
        """What perception reports of moving obstacle i's motion, as the corrector takes it
        (SAFE-14): how far its pose moved over the last control step, per second (a box its
        centre's `velocity_m_s`, a capsule each end's `a_velocity_m_s`, `b_velocity_m_s`), and
        the bounds the plan holds under. The speed bound is the scenario's `max_speed_m_s` (a
        mean velocity is no faster). The acceleration bound is twice the scenario's
        `max_accel_m_s2`: the mean over the last step is off the velocity now by up to
        ½·a·h (h the control step), so a prediction from it errs by up to ½·a·h·t + ½·a·t²,
        at most a·t² = ½·(2a)·t² for t ≥ h, which every step of a plan is."""
        o = self.scenario.obstacles[i]
        bounds = {
            "max_speed_m_s": o.max_speed_m_s,
            "max_accel_m_s2": MEASUREMENT_LAG_FACTOR * o.max_accel_m_s2,
        }
        t_steps = self.sim.data.time / self.control_timestep
        now, before = o.at(t_steps), o.at(t_steps - 1.0)
        rate = 1.0 / self.control_timestep

        def velocity(p1, p0) -> list[float]:
            return [float((a - b) * rate) for a, b in zip(p1, p0, strict=True)]

        if hasattr(now, "a_m"):
            return {
                "a_velocity_m_s": velocity(now.a_m, before.a_m),
                "b_velocity_m_s": velocity(now.b_m, before.b_m),
                **bounds,
            }
        return {"velocity_m_s": velocity(now.center_m, before.center_m), **bounds}

    def _move_obstacles(self) -> bool:
        """Put every moving obstacle that has appeared where its path has it at the simulator's
        time (each physics substep, and at each control step's end); whether any moved."""
        t_steps = self.sim.data.time / self.control_timestep
        m = self.mj_model
        moved = False
        for i, (o, bid) in enumerate(
            zip(self.scenario.obstacles, self.obstacle_body_ids, strict=True)
        ):
            if not o.moves or t_steps < o.appear_at_step:
                continue
            now = o.at(t_steps)
            self.obstacle_centers_m[i] = np.asarray(now.center_m) + self.obstacle_shifts_m[i]
            m.body_pos[bid] = self.obstacle_centers_m[i]
            m.body_quat[bid] = now.quat_wxyz
            moved = True
        return moved

    def _pre_action(self, action, policy_step=False):
        # Runs once per physics substep, after the collision pass: count contacts here.
        self.monitor.record_substep(self.mj_model, self.mj_data, self.sim.data.time)
        self._move_obstacles()
        super()._pre_action(action, policy_step)

    def _post_action(self, action):
        reward, done, info = super()._post_action(action)
        step = self.timestep
        changed = self._move_obstacles()
        for i, bid in enumerate(self.obstacle_body_ids):
            if self.scenario.obstacles[i].appear_at_step == step:
                self._place_obstacle(i, bid, visible=True)
                changed = True
        if changed:
            mujoco.mj_forward(self.mj_model, self.mj_data)
        if self._reward_terms()["total"] >= TERMINATE_FRACTION * R_MAX:
            done = True
        return reward, done, info

    # ---- task quantities ---------------------------------------------------------------------
    @property
    def mj_model(self) -> mujoco.MjModel:
        """The compiled MuJoCo model (rebuilt by a hard reset: read it again after one)."""
        return self.sim.model._model

    @property
    def mj_data(self) -> mujoco.MjData:
        return self.sim.data._data

    @property
    def closed_gripper_qpos(self) -> np.ndarray:
        """The finger joint positions closed on the peg (settled once, at the first reset)."""
        if self._closed_gripper_qpos is None:
            raise RuntimeError("reset the env first: the closed finger state is settled there")
        return self._closed_gripper_qpos.copy()

    def arm_q(self) -> np.ndarray:
        return self.mj_data.qpos[self.arm_qpos_idx].copy()

    def arm_qd(self) -> np.ndarray:
        return self.mj_data.qvel[self.arm_qvel_idx].copy()

    def peg_tip_m(self) -> np.ndarray:
        d = self.mj_data
        rot = d.xmat[self.eef_body_id].reshape(3, 3)
        return d.xpos[self.eef_body_id] + rot @ task_model.peg_tip_local_m()

    def eef_m(self) -> np.ndarray:
        return self.mj_data.xpos[self.eef_body_id].copy()

    def peg_grasped(self) -> bool:
        return bool(
            self._check_grasp(self.robots[0].gripper["right"], [task_model.peg_geom_name()])
        )

    def _reward_terms(self) -> dict:
        r_reach, r_y = reach_terms(self.peg_tip_m(), self.eef_m(), self.scenario.goal_m)
        r_grip = 0.0 if self.peg_grasped() else GRIPPER_OPEN_PENALTY
        return {
            "reach": r_reach,
            "y_align": r_y,
            "close_gripper": r_grip,
            "total": r_reach + 0.5 * r_y + r_grip,
        }

    def reward(self, action=None):
        """Appendix E: R_reach + 0.5 R_y_align + R_close_gripper, normalised by R_MAX; at >= 97.5 %
        the step earns the full reward (1.0) and the episode ends."""
        total = self._reward_terms()["total"]
        if total >= TERMINATE_FRACTION * R_MAX:
            return 1.0
        return total / R_MAX

    def _check_success(self):
        t = self.scenario.target
        tip = self.peg_tip_m()
        top = t.center_m[2] + t.half_extents_m[2]
        dx = abs(tip[0] - t.center_m[0]) <= t.half_extents_m[0] + SUCCESS_XY_MARGIN_M
        dy = abs(tip[1] - t.center_m[1]) <= t.half_extents_m[1] + SUCCESS_XY_MARGIN_M
        dz = top - SUCCESS_MIN_DEPTH_M <= tip[2] <= top + SUCCESS_MAX_HEIGHT_M
        return bool(dx and dy and dz)

    def min_distance_m(self, distmax: float = 0.5) -> tuple[float, str]:
        """Closest distance between robot geoms and table/obstacle geoms (MuJoCo's geometry)."""
        return self.scene_geoms.min_distance(self.mj_model, self.mj_data, distmax)
