"""`SafetyWrapper`: corrected execution inside `env.step`, for anyone holding a gymnasium env.

    env = SafetyWrapper(ReachGymEnv(load("middle")))          # the corrector in-process
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(policy.act(obs))
    info["correction"]  # {"status": "ok", "executed_points": 2, "certificate_m": 0.031, ...}

Each `step(action)` is one round of the paper's Algorithm 1 (`ikq_sim.corrected`): the action's
joint part becomes the proposal q1 = q0 + clip(step) (the step clipped to ±`action_clip_rad`),
the corrector returns a certified trajectory, and its first `n_points` points run in the
simulator (fewer when the episode ends, an obstacle appears or the measured arm leaves the
plan's tube; one holding step when there is no usable answer). The reward returned is the sum
over the simulator steps it ran. In training (SB3: `SAC("MlpPolicy", SafetyWrapper(env))`) the
learner then only ever sees corrected execution.

The wrapper reads the arm's measured joint state and drives its controller through an adapter
(`ikq_sim.arm_io`): `ReachArm` for the reach task's `ReachGymEnv` (either shipped arm, the
scenario's `robot`), `RobosuiteArm` for any robosuite single-arm env under robosuite's delta
`JOINT_POSITION` controller (stock `Lift`, through `GymWrapper` or not), both found by
themselves; `TaskSpaceArm(env)` for a policy that speaks robosuite's `OSC_POSE` deltas (the
wrapper's action space is then those six numbers and the gripper's; `info["correction"]` adds
the inverse kinematics' residual, `ik_error_m` / `ik_error_rad`); any other env passes its own
as `arm`. The corrector plans with the adapter's model
of the arm (`arm.robot`) and its controller (`arm.overrides`). The obstacles the corrector
avoids are those `obstacles` gives: a list, or a callable of the env returning one, in the
corrector's JSON form (`kind`, `center_m`, `half_extents_m`, `quat_wxyz`; capsules `a_m`,
`b_m`, `radius_m`; `ikq_sim.arm_io.mujoco_obstacles` makes them from MuJoCo geoms). For the
reach task the default is the scenario's, once they appeared; another env must give them.

Detours (`detour = "imagined"`, the default; `ikq_sim.detour`, docs/corrector.md) need the
policy itself: the loop imagines it to know where it wants to go. Pass it as `policy` (anything
with `act(obs)`), and an arm stuck in front of a block is taken around it as in the evaluation;
without it the wrapper only corrects the actions it is given.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from ikq_sim.arm_io import ReachArm, RobosuiteArm, TaskSpaceArm
from ikq_sim.corrected import CorrectedExecution, LocalCorrector, detours_for

# Our configuration (experiments/table1.toml, chosen on tuning seeds): 2 of the 10 points.
DEFAULT_N_POINTS = 2


class SafetyWrapper(gym.Wrapper):
    """`corrector`: a client with `solve(request)` and `params` (default: a `LocalCorrector`,
    the corrector in-process with the arm's model and the defaults of its controller;
    `ZenohCorrector` reaches `ikq-corrector serve`). `n_points`: corrected points executed per
    step, 1 to the points of one correction (`ikq_sim.corrected.points_per_correction`: 11 by
    default). `obstacles`, `arm`: see the module docs. `policy`: the policy whose actions
    `step` gets, for detours (the reach task's only)."""

    def __init__(
        self,
        env,
        corrector=None,
        n_points: int = DEFAULT_N_POINTS,
        obstacles=None,
        policy=None,
        arm=None,
    ):
        super().__init__(env)
        self.arm = arm if arm is not None else default_arm(env)
        if corrector is None:
            corrector = LocalCorrector(
                robot=self.arm.robot, overrides=self.arm.overrides, tool=self.arm.tool
            )
        self.corrector = corrector
        self.n_points = n_points
        self.obstacles = obstacles
        self.policy = policy
        if policy is not None and not isinstance(self.arm, ReachArm):
            raise ValueError("policy: detours are the reach task's (they plan to its goal)")
        if isinstance(self.arm, TaskSpaceArm):  # the policy speaks OSC_POSE deltas
            self.action_space = gym.spaces.Box(-1.0, 1.0, (self.arm.action_dim(),), np.float32)
        self.execution = self._new_execution()

    def _new_execution(self) -> CorrectedExecution:
        detours = None
        if self.policy is not None:
            detours = detours_for(self.env, self.policy, self.corrector.params)
        return CorrectedExecution(
            self.env,
            self.corrector,
            self.n_points,
            obstacles=self.obstacles,
            detours=detours,
            arm=self.arm,
        )

    def reset(self, **kwargs):
        """A new episode: the loop's memory (last safe configuration, hold) starts afresh."""
        out = self.env.reset(**kwargs)
        self.execution = self._new_execution()
        return out

    def step(self, action):
        obs, reward, terminated, truncated, info = self.execution.step(action)
        reply = self.execution.last_reply
        if reply is not None and reply.pose_error is not None:
            # a pose proposal: how far from the asked pose the certified motion ends
            error_m, error_rad, reached = reply.pose_error
            info["correction"] = {
                **info["correction"],
                "pose_error_m": error_m,
                "pose_error_rad": error_rad,
                "pose_reached": reached,
            }
        return obs, reward, terminated, truncated, info

    @property
    def stats(self):
        """This episode's correction counts (`ikq_sim.corrected.CorrectionStats`)."""
        return self.execution.stats


def default_arm(env):
    """The adapter of an env that has one built in: the reach task's, or a robosuite env's."""
    inner = env.unwrapped
    if hasattr(inner, "task"):
        return ReachArm(env)
    if hasattr(inner, "robots") and hasattr(inner, "sim"):
        return RobosuiteArm(env)
    raise TypeError(
        f"arm: SafetyWrapper reads and drives the arm through an adapter (ikq_sim.arm_io); "
        f"{type(inner).__name__} has none built in, pass arm="
    )
