"""`python -m ikq_sim.export.arm_poses`: another arm's start and failsafe poses, matched to the
Kinova's.

For each of the Kinova's poses (the scenario start and the three failsafe presets), solves for
joint positions of the other arm that put its eef frame where the Kinova's is, in position and
orientation, on MuJoCo's compiled models of both tasks: a least-squares solve inside the joint
limits, first pulled weakly towards a seed (robosuite's own home pose for that arm, turned
towards the pose), then without the pull. Prints them as `ikq_sim.task_model` holds them;
`python-sim/tests/test_arms.py` checks that the committed poses still match.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace

import mujoco
import numpy as np
from scipy.optimize import least_squares

from ikq_sim import arms, task_model
from ikq_sim.corrected import default_buffer_m

# How much a radian of orientation error weighs against a metre of position error.
ROTATION_WEIGHT_M = 0.1
# Keep this far inside each joint limit (rad).
LIMIT_MARGIN_RAD = 0.05
SEED_PULL = 0.02
# A derived arm's poses (`find_poses`): how close to the Kinova's eef pose, how many seeded
# starts beside robosuite's home pose, and how far from everything the pose must be.
REACH_TOL_M = 1e-3
REACH_TOL_RAD = 1e-2
SEEDS = 12
SEED = 11


def eef_pose(env, q) -> tuple[np.ndarray, np.ndarray]:
    """World position and rotation of the eef frame at arm joints `q` (MuJoCo's kinematics)."""
    m, d = env.mj_model, env.mj_data
    d.qpos[env.arm_qpos_idx] = q
    mujoco.mj_kinematics(m, d)
    return d.xpos[env.eef_body_id].copy(), d.xmat[env.eef_body_id].reshape(3, 3).copy()


def pose_error(env, q, p_goal, r_goal) -> np.ndarray:
    """Position error (m) and the rotation error vector (rad, scaled by ROTATION_WEIGHT_M)."""
    p, r = eef_pose(env, q)
    rel = r_goal.T @ r
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rel.reshape(-1))
    rot = np.zeros(3)
    mujoco.mju_quat2Vel(rot, quat, 1.0)
    return np.r_[p - p_goal, ROTATION_WEIGHT_M * rot]


def joint_bounds(env) -> tuple[np.ndarray, np.ndarray]:
    m = env.mj_model
    ids = [m.dof_jntid[i] for i in env.arm_qvel_idx]
    lo = np.array([m.jnt_range[j][0] if m.jnt_limited[j] else -math.pi for j in ids])
    hi = np.array([m.jnt_range[j][1] if m.jnt_limited[j] else math.pi for j in ids])
    return lo + LIMIT_MARGIN_RAD, hi - LIMIT_MARGIN_RAD


def solve(env, p_goal, r_goal, seed) -> tuple[np.ndarray, float]:
    """Joint positions that reach (p_goal, r_goal), and the remaining error norm."""
    lo, hi = joint_bounds(env)
    seed = np.clip(seed, lo, hi)
    near = least_squares(
        lambda q: np.r_[pose_error(env, q, p_goal, r_goal), SEED_PULL * (q - seed)],
        seed,
        bounds=(lo, hi),
    ).x
    out = least_squares(
        lambda q: pose_error(env, q, p_goal, r_goal),
        near,
        bounds=(lo, hi),
        xtol=1e-14,
        ftol=1e-14,
        gtol=1e-14,
    )
    return out.x, float(np.linalg.norm(out.fun))


def build_env(arm: task_model.Arm | str = task_model.DEFAULT_ARM):
    """The task with `arm` (an Arm or its name) in the obstacle-free training scene, reset: the
    Kinova's `train`, the arm's start pose in place of the Kinova's."""
    from ikq_sim.env.reach_env import ReachPegEnv
    from ikq_sim.env.scenario import load

    arm = arms.arm(arm) if isinstance(arm, str) else arm
    if arm.name == task_model.DEFAULT_ARM:
        scenario = load("train")  # its start as the file writes it (-1.5707963, not -pi/2)
    else:
        scenario = replace(
            load("train"),
            name=f"{arm.name}-train",
            robot=arm.name,
            initial_q_rad=tuple(arm.initial_q_rad),
        )
    env = ReachPegEnv(scenario, seed=0, arm=arm)
    env.reset()
    return env


def matched_poses(robot: str) -> dict[str, np.ndarray]:
    """The Kinova's start and failsafe poses, as joint positions of the hand-written `robot`
    (exactly: within 1e-6 of its eef pose, from robosuite's home pose turned towards it)."""
    kinova = build_env(task_model.DEFAULT_ARM)
    other = build_env(robot)
    out = {}
    for name, (p_goal, r_goal) in kinova_targets(kinova).items():
        out[name], err = solve(other, p_goal, r_goal, home_seed(other, p_goal))
        if err > 1e-6:
            raise RuntimeError(f"{robot} cannot reach the Kinova's {name} pose (error {err:.3g})")
    return out


def kinova_targets(kinova) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The eef pose (position, rotation) of each of the Kinova's task poses."""
    poses = {"initial": task_model.KINOVA3.initial_q_rad, **task_model.KINOVA3.failsafe_q_rad}
    return {name: eef_pose(kinova, np.asarray(q)) for name, q in poses.items()}


def home_seed(env, p_goal) -> np.ndarray:
    """robosuite's home pose of the arm, its first joint turned towards `p_goal`."""
    seed = np.asarray(env.robots[0].robot_model.init_qpos, dtype=float).copy()
    base = env.mj_data.xpos[
        mujoco.mj_name2id(env.mj_model, mujoco.mjtObj.mjOBJ_BODY, env.arm.body_names()[0])
    ]
    seed[0] = math.atan2(p_goal[1] - base[1], p_goal[0] - base[0])
    return seed


def find_poses(
    kinova, env, arm: task_model.Arm, mujoco_clearance_m, self_clearance_m
) -> dict[str, np.ndarray]:
    """Start and failsafe poses of an arm derived from robosuite (`env` is its task): for each
    of the Kinova's task poses, joint positions that put this arm's eef within REACH_TOL_M and
    REACH_TOL_RAD of the Kinova's, from robosuite's home pose and SEEDS seeded draws inside the
    limits, at least the corrector's default buffer_m from everything on MuJoCo's geometry
    (`mujoco_clearance_m(q)`: the table, the mount, the arm's own pairs that can touch),
    keeping the one farthest from everything in that and in `self_clearance_m(q)`, the arm's
    own clearance in the corrector's capsules. A RuntimeError names a pose no draw reaches
    collision-free."""
    lo, hi = joint_bounds(env)
    rng = np.random.default_rng(SEED)
    draws = [rng.uniform(lo, hi) for _ in range(SEEDS)]
    out = {}
    for name, (p_goal, r_goal) in kinova_targets(kinova).items():
        best, best_score, reached = None, -np.inf, -np.inf
        for seed in (home_seed(env, p_goal), *draws):
            q, _ = solve(env, p_goal, r_goal, seed)
            err = pose_error(env, q, p_goal, r_goal)
            if np.linalg.norm(err[:3]) > REACH_TOL_M:
                continue
            if np.linalg.norm(err[3:]) / ROTATION_WEIGHT_M > REACH_TOL_RAD:
                continue
            clear = mujoco_clearance_m(q)
            reached = max(reached, clear)
            score = min(clear, self_clearance_m(q))
            if clear >= default_buffer_m() and score > best_score:
                best, best_score = q, score
        if best is None:
            found = "none reached it" if reached == -np.inf else f"the best is {reached:.4f} m"
            raise RuntimeError(
                f"{arm.robot}: no collision-free pose puts the eef where the Kinova's {name} "
                f"pose does ({1 + SEEDS} starts; {found}, {default_buffer_m()} m needed)"
            )
        ref = home_seed(env, p_goal) if name == "initial" else out["initial"]
        out[name] = nearest_turn(best, ref, lo, hi)
    return out


def nearest_turn(q: np.ndarray, ref: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """q with each joint moved by whole turns to the angle nearest `ref` inside [lo, hi] (the
    same pose: a joint with more than a turn of range reaches it at several angles, and a
    preset a turn away from the start would have the arm wind a whole turn to reach it)."""
    turns = np.round((ref - q) / (2 * math.pi))
    moved = q + 2 * math.pi * turns
    return np.where((moved >= lo) & (moved <= hi), moved, q)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m ikq_sim.export.arm_poses",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    others = sorted(set(task_model.ARMS) - {task_model.DEFAULT_ARM})
    ap.add_argument("--robot", default=others[0], choices=others)
    args = ap.parse_args(argv)
    for name, q in matched_poses(args.robot).items():
        print(f"{name}: ({', '.join(f'{x:.6f}' for x in q)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
