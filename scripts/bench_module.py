"""What calling the corrector costs from Python, beside what the solve itself costs: the module
`ikinqp` in-process (`correct` with lists, arrays, or arrays and a prepared `ikinqp.Scene`;
`correct_json` with JSON) and, for comparison, the
`ikq-corrector solve --lines` child process, on the worked example (free space) and a
contact-rich request. Per call: wall time measured around the call, minus the solve time the
library measured inside it. Build the module in release first (IKQ_PROFILE=release bash
scripts/setup.sh).

    .venv/bin/python scripts/bench_module.py [--calls 3000]

Goal (issue 16): the in-process call ≤ 5 µs above the solve at the median.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import ikinqp
import numpy as np

REPO = Path(__file__).resolve().parents[1]


def requests() -> dict[str, dict]:
    base = json.loads((REPO / "tests" / "fixtures" / "solve_request.json").read_text())
    at = {
        link["name"]: np.asarray(link["position_m"])
        for link in ikinqp.Corrector().fk(base["q0_rad"])["links"]
    }
    rich = json.loads(json.dumps(base))
    rich["scene"]["obstacles"][0].update(
        center_m=(at["eef"] + [0.0, -0.15, 0.0]).tolist(), half_extents_m=[0.03, 0.03, 0.03]
    )
    rich["q1_rad"] = (np.asarray(base["q0_rad"]) + [0.2, 0.1, 0, 0, 0, 0, 0]).tolist()
    return {"worked example": base, "contact-rich": rich}


def p50(xs) -> float:
    return statistics.median(xs)


def paths(c, child, req: dict) -> dict:
    """One call per path, each returning the solve time the library measured."""
    text = json.dumps(req)
    obstacles = req["scene"]["obstacles"]

    def typed():
        return c.correct(req["q0_rad"], req["qd0_rad_s"], req["q1_rad"], obstacles).solve_time_us

    arrays = [np.asarray(req[k], dtype=np.float64) for k in ("q0_rad", "qd0_rad_s", "q1_rad")]

    def typed_arrays():
        return c.correct(*arrays, obstacles).solve_time_us

    scene = ikinqp.Scene(obstacles)

    def prepared():
        return c.correct(*arrays, scene).solve_time_us

    def as_json():
        return json.loads(c.correct_json(text))["solve_time_us"]

    def lines():
        child.stdin.write(text + "\n")
        child.stdin.flush()
        return json.loads(child.stdout.readline())["solve_time_us"]

    return {
        "ikinqp.correct (lists)": typed,
        "ikinqp.correct (arrays)": typed_arrays,
        "ikinqp.correct (arrays, Scene)": prepared,
        "correct_json": as_json,
        "solve --lines": lines,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--calls", type=int, default=3000)
    ap.add_argument("--bin", type=Path, default=REPO / "target" / "release" / "ikq-corrector")
    args = ap.parse_args(argv)
    c = ikinqp.Corrector()
    child = subprocess.Popen(
        [str(args.bin), "solve", "--lines"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    print(f"bench_module: {args.calls} calls each; µs, median (p99)")
    print("| request | path | call | solve | call − solve |")
    print("|---|---|---:|---:|---:|")
    for name, req in requests().items():
        for path, call in paths(c, child, req).items():
            walls, solves = [], []
            for _ in range(args.calls):
                t0 = time.perf_counter()
                solve_us = call()
                walls.append((time.perf_counter() - t0) * 1e6)
                solves.append(solve_us)
            over = sorted(w - s for w, s in zip(walls, solves, strict=True))
            walls.sort()
            solves.sort()
            p99 = int(0.99 * len(over))
            print(
                f"| {name} | {path} | {p50(walls):.1f} ({walls[p99]:.1f}) | "
                f"{p50(solves):.1f} ({solves[p99]:.1f}) | {p50(over):.1f} ({over[p99]:.1f}) |"
            )
    child.stdin.close()
    child.wait(5)
    return 0


if __name__ == "__main__":
    sys.exit(main())
