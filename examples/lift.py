"""Your own env behind the corrector: robosuite's stock `Lift` (not the reach task), its arm
under robosuite's own delta JOINT_POSITION controller, an 8 cm box added in the arm's way, and a
seeded random policy that pushes the shoulder forward (the gripper down into the table and back
into the box). The same seed runs once alone and once through `ikq_sim.SafetyWrapper`, which
finds the arm's adapter itself (`ikq_sim.arm_io.RobosuiteArm`: the corrector's model of the arm,
checked against the env's, without the reach task's peg, planning with robosuite's controller
gains) and is told where the table and the box are (`mujoco_obstacles`). MuJoCo's geometry
measures the outcome: what the robot touched, and its closest distance to the table or the box.
With `--task-space` the policy speaks robosuite's OSC_POSE deltas instead (pushing the end
effector down): alone under robosuite's OSC controller, corrected through
`ikq_sim.arm_io.TaskSpaceArm` (each target pose is the proposal; the corrector solves its
inverse kinematics inside its QP and certifies the motion).

    .venv/bin/python examples/lift.py --robot Panda --seed 0
    .venv/bin/python examples/lift.py --robot UR5e --task-space
"""

from __future__ import annotations

import argparse
import sys

import mujoco
import numpy as np
from ikq_sim.env.metrics import geom_distance

BOX_NAME = "added_box"
ASIDE = (-0.1, 0.25, 0.9)  # the box beside the pushed arm's path
IN_THE_WAY = (-0.23, 0.0, 0.85)  # ... in it


def lift(robot: str, controller: str = "JOINT_POSITION", box=ASIDE, horizon: int = 300):
    """Stock `Lift` with `robot`, robosuite's default `controller` for the arm, and a fixed 8 cm
    box added with its centre at `box` (None: no box); `GymWrapper`-ed."""
    from robosuite.controllers import load_composite_controller_config, load_part_controller_config
    from robosuite.environments.manipulation.lift import Lift
    from robosuite.wrappers import GymWrapper

    class LiftWithBox(Lift):
        def _load_model(self):
            super()._load_model()
            if box is not None:
                from robosuite.utils.mjcf_utils import new_body, new_geom

                body = new_body(name=BOX_NAME, pos=box)
                body.append(
                    new_geom(
                        name=BOX_NAME, type="box", size=(0.04, 0.04, 0.04), rgba=(0.9, 0.2, 0.2, 1)
                    )
                )
                self.model.worldbody.append(body)

    cfg = load_composite_controller_config(controller="BASIC", robot=robot)
    part = load_part_controller_config(default_controller=controller)
    cfg["body_parts"]["right"] = {**part, "gripper": {"type": "GRIP"}}
    env = LiftWithBox(
        robots=robot,
        controller_configs=cfg,
        has_renderer=False,
        has_offscreen_renderer=False,
        use_camera_obs=False,
        horizon=horizon,
        # robosuite draws the start's noise from an unseeded generator (robots/robot.py): off,
        # so a seed gives one episode
        initialization_noise=None,
    )
    return GymWrapper(env)


def robot_contacts(env) -> list[tuple[str, str]]:
    """MuJoCo's contacts between the robot (arm or gripper) and the table or the added box."""
    m, d = env.unwrapped.sim.model._model, env.unwrapped.sim.data._data
    name = lambda g: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""  # noqa: E731
    out = []
    for c in d.contact[: d.ncon]:
        a, b = name(c.geom1), name(c.geom2)
        for x, y in ((a, b), (b, a)):
            if x.startswith(("robot0_", "gripper0_")) and y in ("table_collision", BOX_NAME):
                out.append((x, y))
    return out


def closest_m(env) -> float:
    """MuJoCo's closest distance between the robot's collision geoms and the table or the box."""
    m, d = env.unwrapped.sim.model._model, env.unwrapped.sim.data._data
    robot = [
        g
        for g in range(m.ngeom)
        if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "").startswith(
            ("robot0_", "gripper0_")
        )
        and m.geom_contype[g] | m.geom_conaffinity[g]
    ]
    world = [
        mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("table_collision", BOX_NAME)
    ]
    return min(geom_distance(m, d, r, w, 1.0, np.zeros(6)) for r in robot for w in world)


class Pushing:
    """A seeded random policy for an arm of `dof` joints pushing its shoulder (the second joint)
    forward: the gripper goes down (into the table) and back (into a box put IN_THE_WAY); the
    gripper stays open. Uncorrected the Panda touches within 300 steps (the tests assert it)."""

    def __init__(self, seed: int, dof: int = 7):
        self.rng = np.random.default_rng(seed)
        self.bias = np.zeros(dof)
        self.bias[1] = 0.8

    def act(self, obs=None):
        noise = self.rng.uniform(-0.4, 0.4, len(self.bias))
        return np.r_[np.clip(self.bias + noise, -1, 1), 0.0]


class PushingDown:
    """A seeded random policy in robosuite's OSC_POSE space: the end effector down 3 cm a step
    (and so into the table), with noise; the gripper open."""

    def __init__(self, seed: int, dof: int = 7):
        self.rng = np.random.default_rng(seed)

    def act(self, obs=None):
        bias = np.array([0, 0, -0.6, 0, 0, 0])
        return np.r_[np.clip(bias + self.rng.uniform(-0.5, 0.5, 6), -1, 1), 0.0]


def run(env, policy, steps: int) -> tuple[set, float]:
    """`steps` of `policy` on `env`: what the robot touched, and its closest distance."""
    touched, closest = set(), np.inf
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(policy.act())
        touched |= {w for _, w in robot_contacts(env)}
        closest = min(closest, closest_m(env))
        if terminated or truncated:
            break
    return touched, closest


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--robot", default="Panda", help="a robosuite arm with a shipped model")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=300, help="control steps (20 Hz)")
    p.add_argument(
        "--task-space",
        action="store_true",
        help="the policy speaks robosuite's OSC_POSE deltas (alone: under robosuite's OSC "
        "controller; corrected: ikq_sim.arm_io.TaskSpaceArm)",
    )
    args = p.parse_args(argv)

    from ikq_sim import SafetyWrapper
    from ikq_sim.arm_io import TaskSpaceArm, mujoco_obstacles

    make = PushingDown if args.task_space else Pushing
    alone = lift(
        args.robot,
        controller="OSC_POSE" if args.task_space else "JOINT_POSITION",
        box=IN_THE_WAY,
        horizon=args.steps,
    )
    alone.reset(seed=args.seed)
    dof = len(alone.unwrapped.robots[0]._ref_joint_pos_indexes)
    touched, closest = run(alone, make(args.seed, dof), args.steps)
    head = f"lift ({args.robot}{', task space' if args.task_space else ''}) seed {args.seed}"
    print(f"{head} alone: touched={sorted(touched)} closest={closest:.4f} m")
    env = lift(args.robot, box=IN_THE_WAY, horizon=args.steps)
    sim = env.unwrapped.sim
    scene = mujoco_obstacles(sim.model._model, sim.data._data, ["table_collision", BOX_NAME])
    arm = TaskSpaceArm(env) if args.task_space else None
    safe = SafetyWrapper(env, obstacles=scene, n_points=1, arm=arm)
    safe.reset(seed=args.seed)
    touched, closest = run(safe, make(args.seed, dof), args.steps)
    print(
        f"{head} corrected: touched={sorted(touched)} "
        f"closest={closest:.4f} m ({safe.stats.corrected} of {safe.stats.calls} steps corrected)"
    )
    return 1 if touched else 0


if __name__ == "__main__":
    sys.exit(main())
