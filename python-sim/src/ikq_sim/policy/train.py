"""`ikq-train`: SAC (Stable-Baselines3) on the obstacle-free `train` scenario.

Single-threaded torch (two threads beside the simulator were erratic and up to 10x slower here).
Checkpoints (model + replay buffer) every --checkpoint-every steps into --out; --resume continues
from the latest. The deterministic actor is exported to numpy (`policy.npz`) at every checkpoint,
and a row goes to `progress.csv` (steps, success and return of the last 50 episodes, the share that
ended at the reward termination, wall time since this process started: a --resume starts it at 0).

What the learner sees can differ from the environment's reward (Appendix E), each on a flag:
`--learner-reward-floor` clips it from below; `--learner-goal-value` (on by default) pays the step
that ends the episode at the reward termination what staying at the full reward forever would be
worth, 1 / (1 - gamma). Without it, every step near the goal earns about 0.9 and the termination
step earns 1.0 once and nothing after, so arriving costs the learner the rest of the episode's
reward: a policy learns to hover just outside the termination (measured: none of 300 episodes of
the earlier policy ended there).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np

from ikq_sim.provenance import add_version_flag


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="ikq-train", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_version_flag(p)
    p.add_argument("--scenario", default="train", help="shipped name or path (default: train)")
    p.add_argument("--steps", type=int, default=300_000, help="total environment steps")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("runs/train"), help="checkpoint directory")
    p.add_argument("--resume", action="store_true", help="continue from the latest checkpoint")
    p.add_argument("--checkpoint-every", type=int, default=10_000)
    p.add_argument(
        "--start-offset-rad",
        type=float,
        nargs=2,
        default=(-1.2, 0.0),
        metavar=("LO", "HI"),
        help="training curriculum: joint 1 starts offset by U(LO, HI) rad (default: anywhere "
        "between the start and just past the goal)",
    )
    p.add_argument(
        "--start-spread-prob",
        type=float,
        default=0.7,
        help="training curriculum: share of episodes with the offset start",
    )
    p.add_argument(
        "--goal-start-prob",
        type=float,
        default=0.0,
        help="training curriculum: share of episodes that start on the way from the scenario's "
        "start to a configuration inside the reward termination (found at start-up by "
        "goal_configuration)",
    )
    p.add_argument(
        "--goal-start-noise-rad",
        type=float,
        default=0.15,
        help="training curriculum: those starts move each joint by U(-X, X) rad",
    )
    p.add_argument(
        "--horizon-steps",
        type=int,
        default=100,
        help="training episode length (evaluation uses the scenario's)",
    )
    p.add_argument("--learning-starts", type=int, default=2_000)
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--gamma", type=float, default=0.98)
    p.add_argument(
        "--ent-coef",
        default="auto_0.05",
        help="SAC entropy coefficient; auto_X tunes it starting from X (SB3's default "
        "start of 1.0 outweighs the reach reward for tens of thousands of steps)",
    )
    p.add_argument(
        "--learner-reward-floor",
        type=float,
        default=None,
        help="experiment: the learner sees max(reward, FLOOR) (e.g. -1: the -100 open-gripper "
        "penalty stops dominating the critic, but opening the gripper gets cheap). The "
        "environment's reward is unchanged; off by default",
    )
    p.add_argument(
        "--learner-goal-value",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="the learner's reward for the step that ends the episode at the reward termination "
        "is 1 / (1 - gamma), the value of the full reward kept forever (default: on)",
    )
    p.add_argument(
        "--corrected",
        type=int,
        default=0,
        metavar="N",
        help="train with the corrector in the loop: every action runs through "
        "ikq_sim.SafetyWrapper executing N corrected points (1 to the points of one "
        "correction, t1_s / dt_s + 1: 11 by default; default 0: off)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    if args.corrected < 0:  # its upper bound is the robot's (`SafetyWrapper` checks it)
        p.error("--corrected must be 0 (off) or >= 1")
    return args


PROGRESS_FIELDS = ("steps", "success_rate_50", "goal_termination_rate_50", "return_50", "wall_s")


def goal_configuration(task) -> np.ndarray:
    """Arm joints near the scenario's start at which the reward reaches its termination (peg tip
    on the goal and the hand above it in y): least squares on MuJoCo's kinematics over the tip's
    offset from the goal and the hand's in y, pulled weakly (0.05 per rad) toward the start, then
    again without the pull. Deterministic for a scenario."""
    import mujoco
    from scipy.optimize import least_squares

    from ikq_sim import task_model
    from ikq_sim.env.reach_env import R_MAX, TERMINATE_FRACTION, reach_terms

    m = task.mj_model
    d = mujoco.MjData(m)
    goal = np.asarray(task.scenario.goal_m)
    q_start = np.asarray(task.scenario.initial_q_rad)
    tip_local = task_model.peg_tip_local_m()

    def offsets(q):
        d.qpos[task.arm_qpos_idx] = q
        mujoco.mj_kinematics(m, d)
        eef = d.xpos[task.eef_body_id]
        tip = eef + d.xmat[task.eef_body_id].reshape(3, 3) @ tip_local
        return np.r_[tip - goal, eef[1] - goal[1]]

    near = least_squares(lambda q: np.r_[offsets(q), 0.05 * (q - q_start)], q_start).x
    q = least_squares(offsets, near, xtol=1e-12, ftol=1e-12).x
    e = offsets(q)  # tip - goal, then the hand's y - the goal's
    r_reach, r_y = reach_terms(goal + e[:3], [0.0, goal[1] + e[3]], goal)
    total = r_reach + 0.5 * r_y
    if total < TERMINATE_FRACTION * R_MAX:
        raise RuntimeError(f"no configuration inside the reward termination found ({total:.4f})")
    return q


def learner_reward(
    reward: float, terminated: bool, floor: float | None, goal_value: float | None
) -> float:
    """What the learner is trained on for one step of environment reward `reward`: the value of an
    absorbing goal (`goal_value`) when the step ended the episode at the reward termination,
    otherwise the reward clipped at `floor` (None: unclipped)."""
    if terminated and goal_value is not None:
        return goal_value
    return reward if floor is None else max(reward, floor)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        import torch
        from stable_baselines3 import SAC  # noqa: F401 (the [train] extra's check)
    except ImportError:
        print("ikq-train needs the [train] extra: pip install 'ikq-sim[train]'", file=sys.stderr)
        return 2
    from ikq_sim.env.scenario import ScenarioError, load

    torch.set_num_threads(1)
    try:
        scenario = load(args.scenario)
    except ScenarioError as e:
        print(f"ikq-train: {e}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    try:
        env = training_env(args, dataclasses.replace(scenario, horizon_steps=args.horizon_steps))
    except ValueError as e:
        print(f"ikq-train: {e}", file=sys.stderr)
        return 2
    model, reset_timesteps = learner(args, env)
    done_steps = 0 if reset_timesteps else model.num_timesteps
    cb = progress(args, done_steps)
    remaining = max(args.steps - done_steps, 0)
    model.learn(total_timesteps=remaining, callback=cb, reset_num_timesteps=reset_timesteps)
    cb.checkpoint()
    cb.bar.close()
    print(f"ikq-train: {model.num_timesteps} steps; checkpoint and policy.npz in {args.out}")
    return 0


def training_env(args, scenario):
    """The env the learner sees: the reach task with the training start distribution,
    corrected where `--corrected` asks (`SafetyWrapper`), its reward the learner's
    (`learner_reward`; the env's own kept in `info["env_reward"]`)."""
    import gymnasium as gym

    from ikq_sim.env.gym_env import ReachGymEnv

    goal_q = None
    if args.goal_start_prob > 0:
        goal_q = goal_configuration(ReachGymEnv(scenario).task)
        print(f"ikq-train: goal configuration {np.round(goal_q, 4).tolist()}", flush=True)
    env = ReachGymEnv(
        scenario,
        start_offset_rad=tuple(args.start_offset_rad),
        start_spread_prob=args.start_spread_prob,
        goal_start_q_rad=goal_q,
        goal_start_prob=args.goal_start_prob,
        goal_start_noise_rad=args.goal_start_noise_rad,
    )
    if args.corrected:
        from ikq_sim.safety_wrapper import SafetyWrapper

        try:
            env = SafetyWrapper(env, n_points=args.corrected)
        except ValueError as e:
            raise ValueError(f"--corrected {args.corrected}: {e}") from e
    goal_value = 1.0 / (1.0 - args.gamma) if args.learner_goal_value else None

    class LearnerReward(gym.Wrapper):
        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            info["env_reward"] = reward
            r = learner_reward(reward, terminated, args.learner_reward_floor, goal_value)
            return obs, r, terminated, truncated, info

    return LearnerReward(env)


def learner(args, env):
    """The SAC learner: the checkpoint in `--out` with its replay buffer on `--resume`, else a
    new one; and whether its step count starts from zero."""
    from stable_baselines3 import SAC

    latest = args.out / "latest.zip"
    if args.resume and latest.exists():
        model = SAC.load(latest, env=env, device="cpu")
        buf = args.out / "latest_replay.pkl"
        if buf.exists():
            model.load_replay_buffer(buf)
        return model, False
    model = SAC(
        "MlpPolicy",
        env,
        seed=args.seed,
        device="cpu",
        verbose=0,
        learning_starts=args.learning_starts,
        batch_size=args.batch_size,
        gamma=args.gamma,
        buffer_size=1_000_000,
        ent_coef=args.ent_coef,
    )
    return model, True


def progress(args, done_steps: int):
    """The training callback: a progress bar with the last 50 episodes' success and return,
    and every `--checkpoint-every` steps the checkpoint, its replay buffer, `policy.npz` and a
    row of `progress.csv` (`PROGRESS_FIELDS`)."""
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    from ikq_sim.policy.numpy_policy import from_sb3

    log_path = args.out / "progress.csv"

    class Progress(BaseCallback):
        def __init__(self):
            super().__init__()
            self.bar = tqdm(
                total=args.steps,
                initial=done_steps,
                disable=args.no_progress,
                unit="step",
                dynamic_ncols=True,
            )
            self.returns: deque = deque(maxlen=50)
            self.successes: deque = deque(maxlen=50)
            self.goal_ends: deque = deque(maxlen=50)
            self.saved_at = -1
            self.ep_return = 0.0
            self.t0 = time.time()

        def _on_step(self) -> bool:
            self.bar.update(1)
            info = self.locals["infos"][0]
            self.ep_return += float(info["env_reward"])
            if self.locals["dones"][0]:
                self.returns.append(self.ep_return)
                self.successes.append(float(info.get("is_success", False)))
                self.goal_ends.append(float(not info.get("TimeLimit.truncated", False)))
                self.ep_return = 0.0
                sr = sum(self.successes) / len(self.successes)
                ret = sum(self.returns) / len(self.returns)
                self.bar.set_postfix(success=f"{sr:.2f}", ret=f"{ret:.1f}")
            if self.num_timesteps % args.checkpoint_every == 0:
                self.checkpoint()
            return True

        def checkpoint(self):
            if self.model.num_timesteps == self.saved_at:
                return
            self.saved_at = self.model.num_timesteps
            self.model.save(args.out / "latest.zip")
            self.model.save_replay_buffer(args.out / "latest_replay.pkl")
            from_sb3(self.model).save(args.out / "policy.npz")
            new = not log_path.exists()
            with log_path.open("a", newline="") as f:
                w = csv.writer(f)
                if new:
                    w.writerow(PROGRESS_FIELDS)
                w.writerow(
                    [
                        self.model.num_timesteps,
                        f"{mean(self.successes):.4f}",
                        f"{mean(self.goal_ends):.4f}",
                        f"{mean(self.returns):.3f}",
                        f"{time.time() - self.t0:.1f}",
                    ]
                )

    return Progress()


def mean(values) -> float:
    return sum(values) / len(values) if values else 0.0


if __name__ == "__main__":
    sys.exit(main())
