"""What a pose proposal costs the corrector beside a joint target (docs/corrector.md, task-space
proposals): the library's own solve time (`solve_time_us`) for the worked example's start, in
free space and toward a 6 cm block in front of the gripper, each proposal once as a joint
target and once as a pose of the end effector (`Corrector.correct_pose`). Medians and p99 over
`--calls` calls, after as many to warm up. Build the module in release first
(IKQ_PROFILE=release bash scripts/setup.sh). Run by scripts/bench_pose.py:

    .venv/bin/python scripts/bench_pose.py [--calls 300]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import ikinqp
import numpy as np

REPO = Path(__file__).resolve().parents[4]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--calls", type=int, default=300, help="timed calls per case")
    args = p.parse_args()
    c = ikinqp.Corrector()
    base = json.loads((REPO / "tests" / "fixtures" / "solve_request.json").read_text())
    links = {link["name"]: link for link in c.fk(base["q0_rad"])["links"]}
    eef = np.asarray(links["eef"]["position_m"])
    block = dict(
        base["scene"]["obstacles"][0],
        center_m=(eef + [0.0, -0.15, 0.0]).tolist(),
        half_extents_m=[0.03] * 3,
    )
    q0, qd = np.asarray(base["q0_rad"]), np.zeros(7)
    base_frame = {"frame": "base", "delta": True}
    cases = {
        "joint target, free space": lambda: c.correct(q0, qd, q0 + [0.05, 0, 0, 0, 0, 0, 0]),
        "pose, free space": lambda: c.correct_pose(q0, qd, [0, 0.03, 0], [0, 0, 0], **base_frame),
        "joint target, toward the block": lambda: c.correct(
            q0, qd, q0 + [0.2, 0.1, 0, 0, 0, 0, 0], obstacles=[block]
        ),
        "pose, toward the block": lambda: c.correct_pose(
            q0, qd, [0, -0.2, 0], [0, 0, 0], obstacles=[block], **base_frame
        ),
    }
    for name, call in cases.items():
        for _ in range(args.calls):
            call()
        times = [call().solve_time_us for _ in range(args.calls)]
        p50, p99 = np.percentile(times, [50, 99])
        print(f"{name}: solve p50 {p50:.0f} us, p99 {p99:.0f} us")
