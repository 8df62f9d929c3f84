"""One episode step by step: where the peg tip is relative to the goal (distance, offset, in
the success window or not), MuJoCo's clearance and closest pair, and what drove the step (policy,
corrected point with the corrector's certificate, or hold), every --every steps (--around-min:
the steps around the closest approach instead). Runs the episode locally (the policy, the
simulator and the corrector in-process, the `ikinqp` module) with an experiment file's
corrector parameters, so a cell's failures can be looked at one by one.

    .venv/bin/python scripts/goal_trace.py --scenario far-away --seed 0 --n 7
    .venv/bin/python scripts/goal_trace.py --scenario far-away --seed 0 --baseline
    .venv/bin/python scripts/goal_trace.py --scenario beside-link-8 --seed 8000 --n 9 --around-min
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

import numpy as np

from ikq_sim.env.scenario import load
from ikq_sim.env.scene_gen import KINDS, generate
from ikq_sim.episode import LocalEpisodes
from ikq_sim.modes import Mode
from ikq_sim.policy.numpy_policy import NumpyPolicy


def scenario(name: str):
    """A shipped name, a TOML path, or a scene of the scene sweep as `<kind>-<scene seed>`
    (`ikq_sim.env.scene_gen`, e.g. `beside-link-8`)."""
    kind, _, seed = name.rpartition("-")
    if kind in KINDS and seed.isdigit():
        return generate(kind, int(seed))
    return load(name)


def main(argv=None, repo: Path | None = None) -> int:
    """`repo`: the checkout whose experiments/ it reads (default: the working directory)."""
    repo = repo or Path.cwd()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument(
        "--scenario", default="far-away", help="shipped name, TOML path, or <kind>-<scene seed>"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n", type=int, default=7, help="points executed per correction")
    ap.add_argument("--baseline", action="store_true", help="the policy alone")
    ap.add_argument(
        "--policy",
        type=Path,
        default=None,
        help="an exported actor (.npz; default: the scenario's robot's shipped one)",
    )
    ap.add_argument("--experiment", type=Path, default=repo / "experiments" / "table1.toml")
    ap.add_argument("--every", type=int, default=10, help="print every this many steps")
    ap.add_argument(
        "--around-min", action="store_true", help="print the 15 steps up to the closest approach"
    )
    args = ap.parse_args(argv)
    params = tomllib.loads(args.experiment.read_text()).get("corrector", {})
    local = LocalEpisodes(
        scenario(args.scenario),
        overrides=params,
        policy=None if args.policy is None else NumpyPolicy.load(args.policy),
    )
    env = local.env
    goal = np.asarray(env.task.scenario.goal_m)
    rows = []

    def trace(**f):
        offset = env.task.peg_tip_m() - goal
        rows.append(
            (
                env.steps,
                np.linalg.norm(offset),
                offset,
                env.task._check_success(),
                env.last_distance_m,
                env.last_pair.split("|")[0].removeprefix("gripper0_right_"),
                f["source"],
                f["certificate_m"],
            )
        )

    mode = Mode.BASELINE if args.baseline else Mode.CORRECTED
    r = local.run(args.seed, mode, args.n, trace=trace)
    if args.around_min:
        i = min(range(len(rows)), key=lambda k: rows[k][4])
        shown = rows[max(0, i - 14) : i + 1]
    else:
        shown = rows[:: args.every] + rows[-1:]
    print(
        "step |peg-goal| m  offset x y z (m)        window  clearance m  pair          "
        "source     certificate m"
    )
    for step, d, off, ok, clear, pair, source, cert in shown:
        print(
            f"{step:4d} {d:.4f}       {np.array2string(off, precision=3):22s}  {ok!s:6s}  "
            f"{clear:.4f}       {pair[:12]:12s}  {source:9s}  {cert:.4f}"
        )
    print(f"success: {r.success}, collided: {r.collided}, closest: {r.min_distance_m:.4f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
