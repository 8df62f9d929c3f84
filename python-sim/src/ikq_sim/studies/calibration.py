"""Place each condition's block so the policy alone (baseline) collides at a chosen rate on
calibration seeds, which are never used for evaluation.

The baseline's path does not depend on the block until it touches it (the policy never observes
obstacles), so each calibration seed's obstacle-free path is recorded once, at every physics
substep, with the block parked; whether a block at a given place would have been hit is then
MuJoCo's signed distance between it and every robot geom along that path (robot geom inside the
block: a collision). The episode's own placement jitter (`xy_jitter_m`, drawn from the seed) is
added per seed, so the rate is the scenario's, as evaluation will see it.

The block slides on the table along the horizontal line from its position in the file toward
the target centre (`shift_m` > 0: closer to the target); bisection finds the shift whose rate is
closest to the goal. The file's block is then moved by hand to the printed centre; `--check`
says whether every shipped condition stands where the committed calibration put it.

    .venv/bin/python scripts/calibrate.py                  # all three conditions, ~10 min
    .venv/bin/python scripts/calibrate.py --check          # the scenario files match the run

Writes results/calibration/summary.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

# The paper's baseline collision rates (Table I).
GOALS = {"middle": 1.0, "partial-block": 0.86, "far-away": 0.32}
TOLERANCE = 0.05
CALIBRATION_SEEDS = (20000, 20100)  # [first, end): never evaluation (0-99) nor tuning (10000+)
STRIDE = 5  # check every 5th physics substep (100 Hz; the real runs then count every one)
PARKED_STEP = 10**9  # appear_at_step for the recording: the block never leaves its park


def record_paths(scenario, seeds, policy, stride: int) -> list[dict]:
    """Per seed: qpos at every `stride`-th substep of the obstacle-free baseline episode, and the
    offset the seed's jitter gives each obstacle."""
    from ikq_sim.env.gym_env import ReachGymEnv
    from ikq_sim.env.metrics import CollisionMonitor

    parked = dataclasses.replace(
        scenario,
        obstacles=tuple(
            dataclasses.replace(o, appear_at_step=PARKED_STEP) for o in scenario.obstacles
        ),
    )
    gym = ReachGymEnv(parked)
    path: list[np.ndarray] = []

    class Recorder(CollisionMonitor):
        def record_substep(self, m, d, time_s):
            if self.substeps % stride == 0:
                path.append(d.qpos.copy())
            super().record_substep(m, d, time_s)

    out = []
    for seed in seeds:
        path.clear()
        obs, _ = gym.reset(seed=seed)
        gym.task.monitor = Recorder(gym.task.scene_geoms)  # the reset made a fresh monitor
        gym.task.monitor.reset()
        done = False
        while not done:
            obs, _, terminated, truncated, _ = gym.step(policy.act(obs))
            done = terminated or truncated
        offsets = [
            c - np.asarray(o.center_m)
            for o, c in zip(scenario.obstacles, gym.task.obstacle_centers_m, strict=True)
        ]
        out.append({"seed": seed, "qpos": np.array(path), "offsets": offsets})
    return out


class HitTest:
    """Whether a block at a given centre would be touched along each recorded path: the robot
    geoms' poses are computed once per path; per centre only the geom pairs whose bounding
    spheres overlap get MuJoCo's exact signed distance."""

    def __init__(self, scenario, paths):
        import mujoco

        from ikq_sim.env.gym_env import ReachGymEnv
        from ikq_sim.env.metrics import geom_distance

        self.mujoco, self.geom_distance = mujoco, geom_distance
        task = ReachGymEnv(scenario).task
        m = self.m = task.mj_model
        self.d = mujoco.MjData(m)
        body = task.obstacle_body_ids[0]
        (self.block,) = task.scene_geoms.obstacle_geoms[body]
        self.robot = np.array([int(g) for g in task.scene_geoms.robot_geoms])
        self.reach = m.geom_rbound[self.robot] + m.geom_rbound[self.block]
        self.paths = []
        for p in paths:
            xpos, xmat = [], []
            for q in p["qpos"]:
                self.d.qpos[:] = q
                mujoco.mj_kinematics(m, self.d)
                xpos.append(self.d.geom_xpos[self.robot].copy())
                xmat.append(self.d.geom_xmat[self.robot].copy())
            self.paths.append((np.array(xpos), np.array(xmat), p["offsets"][0]))
        self.d.geom_xmat[self.block] = task.mj_data.geom_xmat[self.block]
        self.fromto = np.zeros(6)

    def hits(self, i: int, center_m: np.ndarray) -> bool:
        xpos, xmat, offset = self.paths[i]
        c = center_m + offset
        near = np.linalg.norm(xpos - c, axis=2) <= self.reach
        d = self.d
        d.geom_xpos[self.block] = c
        for k, j in zip(*np.nonzero(near), strict=True):
            g = self.robot[j]
            d.geom_xpos[g], d.geom_xmat[g] = xpos[k, j], xmat[k, j]
            if self.geom_distance(self.m, d, g, self.block, 0.001, self.fromto) <= 0:
                return True
        return False

    def rate(self, center_m: np.ndarray) -> float:
        return sum(self.hits(i, center_m) for i in range(len(self.paths))) / len(self.paths)


def calibrate(name: str, goal: float, paths, log) -> dict:
    from ikq_sim.env.scenario import load

    scenario = load(name)
    hit = HitTest(scenario, paths)
    block = scenario.obstacles[0]
    start = np.asarray(block.center_m)
    towards = np.asarray(scenario.target.center_m) - start
    towards[2] = 0.0
    u = towards / np.linalg.norm(towards)
    tried = []

    def at(shift_m: float) -> float:
        r = hit.rate(start + shift_m * u)
        tried.append({"shift_m": shift_m, "collision_rate": r})
        log(f"{name}: shift {shift_m:+.4f} m -> baseline collision rate {r:.3f}")
        return r

    half = TOLERANCE / 2
    shift = 0.0
    r = at(0.0)
    if abs(r - goal) > half:
        # bracket, then bisect: the rate grows as the block slides toward the target
        step = 0.02 if r < goal else -0.02
        s, lo, hi = 0.0, None, None
        for _ in range(15):
            s = round(s + step, 4)
            rs = at(s)
            if abs(rs - goal) <= half:
                lo = hi = s
                break
            if (rs > goal) == (step > 0):
                lo, hi = sorted((s - step, s))
                break
        if lo is None:
            raise SystemExit(f"{name}: no shift within 0.3 m reaches rate {goal}")
        while hi - lo > 0.001:
            mid = round((lo + hi) / 2, 4)
            rm = at(mid)
            if abs(rm - goal) <= half:
                break
            lo, hi = (mid, hi) if rm < goal else (lo, mid)
        shift = min(tried, key=lambda t: abs(t["collision_rate"] - goal))["shift_m"]
    center = np.round(start + shift * u, 3)
    return {
        "scenario": name,
        "goal_collision_rate": goal,
        "file_center_m": start.tolist(),
        "xy_jitter_m": list(block.xy_jitter_m),
        "direction": u.tolist(),
        "shift_m": shift,
        "center_m": center.tolist(),
        "collision_rate": hit.rate(center),
        "tried": tried,
    }


def check(summary: dict) -> list[str]:
    from ikq_sim.env.scenario import load

    problems = []
    for c in summary["conditions"]:
        block = load(c["scenario"]).obstacles[0]
        if not np.allclose(block.center_m, c["center_m"], atol=5e-4):
            problems.append(
                f"{c['scenario']}: the file's block stands at {list(block.center_m)}, "
                f"the calibration put it at {c['center_m']}"
            )
        if list(block.xy_jitter_m) != c["xy_jitter_m"]:
            problems.append(f"{c['scenario']}: xy_jitter_m changed since the calibration")
        goal = c["goal_collision_rate"]
        if abs(c["collision_rate"] - goal) > TOLERANCE:
            problems.append(
                f"{c['scenario']}: rate {c['collision_rate']} is not {goal} ± {TOLERANCE}"
            )
    return problems


def main(argv=None, repo: Path | None = None) -> int:
    """`repo`: the checkout whose results/ it writes (default: the working directory)."""
    repo = repo or Path.cwd()
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--scenario", action="append", choices=sorted(GOALS), help="default: all")
    ap.add_argument(
        "--seeds", type=int, nargs=2, default=CALIBRATION_SEEDS, metavar=("FIRST", "END")
    )
    ap.add_argument("--policy", type=Path, help="policy .npz (default: the shipped one)")
    ap.add_argument("--out", type=Path, default=repo / "results" / "calibration")
    ap.add_argument(
        "--check", action="store_true", help="only compare the scenario files with --out"
    )
    args = ap.parse_args(argv)
    summary_path = args.out / "summary.json"
    if args.check:
        problems = check(json.loads(summary_path.read_text()))
        for p in problems:
            print(f"calibrate: {p}", file=sys.stderr)
        return 1 if problems else 0

    from ikq_sim.env.scenario import load
    from ikq_sim.policy.numpy_policy import NumpyPolicy

    def log(s):
        print(s, flush=True)

    names = args.scenario or list(GOALS)
    t0 = time.time()
    # The conditions share start, target and jitter: one obstacle-free path per seed serves all.
    paths = record_paths(load(names[0]), range(*args.seeds), NumpyPolicy.load(args.policy), STRIDE)
    log(f"recorded {len(paths)} obstacle-free paths in {time.time() - t0:.0f} s")
    conditions = [calibrate(name, GOALS[name], paths, log) for name in names]
    args.out.mkdir(parents=True, exist_ok=True)
    summary = {
        "seeds": list(args.seeds),
        "substep_stride": STRIDE,
        "policy": str(args.policy or "shipped"),
        "tolerance": TOLERANCE,
        "wall_s": round(time.time() - t0, 1),
        "conditions": conditions,
    }
    summary_path.write_text(json.dumps(summary, indent=1) + "\n")
    for c in conditions:
        print(f"{c['scenario']}: center_m = {c['center_m']}  (rate {c['collision_rate']:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
