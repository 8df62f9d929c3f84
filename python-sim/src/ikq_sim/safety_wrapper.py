"""`SafetyWrapper`: corrected execution inside `env.step`, for anyone holding a gymnasium env.

    env = SafetyWrapper(ReachGymEnv(load("middle")))          # the corrector in-process
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(policy.act(obs))
    info["correction"]  # {"status": "ok", "executed_points": 2, "certificate_m": 0.031, ...}

Each `step(action)` is one round of the paper's Algorithm 1 (`ikq_sim.corrected`): the action's
joint part becomes the proposal q1 = q0 + clip(action[:dof]), the corrector returns a certified
trajectory, and its first `n_points` points run in the simulator (fewer when the episode ends,
an obstacle appears or the measured arm leaves the plan's tube; one holding step when there is
no usable answer). The reward returned is the sum over the simulator steps it ran. In training
(SB3: `SAC("MlpPolicy", SafetyWrapper(env))`) the learner then only ever sees corrected
execution.

The wrapped env must be the reach task's `ReachGymEnv` (or a gymnasium wrapper of one), with
either shipped arm (the scenario's `robot`: each request names it, and the corrector plans
with that arm's model, gripper and peg included); the wrapper reads the measured joint state
from the env's `task`. The obstacles the corrector avoids are those `obstacles(env)`
returns (default: the scenario's, once they appeared), in the corrector's JSON form (`kind`,
`center_m`, `half_extents_m`, `quat_wxyz`).

Detours (`detour = "imagined"`, the default; `ikq_sim.detour`, docs/corrector.md) need the
policy itself: the loop imagines it to know where it wants to go. Pass it as `policy` (anything
with `act(obs)`), and an arm stuck in front of a block is taken around it as in the evaluation;
without it the wrapper only corrects the actions it is given.
"""

from __future__ import annotations

import gymnasium as gym

from ikq_sim.corrected import CorrectedExecution, LocalCorrector, detours_for

# Our configuration (experiments/table1.toml, chosen on tuning seeds): 2 of the 10 points.
DEFAULT_N_POINTS = 2


class SafetyWrapper(gym.Wrapper):
    """`corrector`: a client with `solve(request)` and `params` (default: a `LocalCorrector`,
    the corrector in-process with the env's robot's default parameters; `ZenohCorrector`
    reaches `ikq-corrector serve`). `n_points`: corrected points executed per step, 1 to the
    points of one correction (`ikq_sim.corrected.points_per_correction`: 11 by default).
    `policy`: the policy whose actions `step` gets, for detours (module docs)."""

    def __init__(
        self,
        env,
        corrector=None,
        n_points: int = DEFAULT_N_POINTS,
        obstacles=None,
        policy=None,
    ):
        super().__init__(env)
        if not hasattr(env.unwrapped, "task"):
            raise TypeError(
                f"SafetyWrapper needs the reach task's ReachGymEnv (it reads the arm's measured "
                f"state from env.task); got {type(env.unwrapped).__name__}"
            )
        robot = env.unwrapped.task.arm.name
        self.corrector = corrector if corrector is not None else LocalCorrector(robot=robot)
        self.n_points = n_points
        self.obstacles = obstacles
        self.policy = policy
        self.execution = self._new_execution()

    def _new_execution(self) -> CorrectedExecution:
        detours = None
        if self.policy is not None:
            detours = detours_for(self.env, self.policy, self.corrector.params)
        return CorrectedExecution(
            self.env, self.corrector, self.n_points, obstacles=self.obstacles, detours=detours
        )

    def reset(self, **kwargs):
        """A new episode: the loop's memory (last safe configuration, hold) starts afresh."""
        out = self.env.reset(**kwargs)
        self.execution = self._new_execution()
        return out

    def step(self, action):
        return self.execution.step(action)

    @property
    def stats(self):
        """This episode's correction counts (`ikq_sim.corrected.CorrectionStats`)."""
        return self.execution.stats
