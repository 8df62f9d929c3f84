"""What each kind of reply costs: contact-rich requests (a cube placed near a link, some starts
inside or near the buffer) streamed through the warm corrector, p50 / p99 / max of the
library's own solve time for each reply status (`ok`, `truncated`, `failsafe`, ...). The
requests are drawn from `--seed` (held out: 20261222 unless told; never the tuning seeds of
any table), each solved `--repeats` times after one warm-up.

    .venv/bin/python scripts/bench_replies.py [--requests 60] [--repeats 20] [--seed 20261222]

Goal (issue 35): p99 ≤ 0.5 ms over every kind of reply, failsafe included. Build the module in
release first (IKQ_PROFILE=release bash scripts/setup.sh); timings on 2 shared cores are noisy:
compare within one run.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import ikinqp
import numpy as np

# The Kinova3's home pose and the shipped task's table; requests are drawn around them.
Q_HOME = np.array([0.0, 0.2, 0.0, 1.8, 0.0, 1.2, -1.5707963])


def draw_requests(n: int, seed: int, corrector) -> list[dict]:
    """`n` requests: a pose near home, a proposal within the clip, a cube near one link (its
    surface between 5 mm inside and 6 cm beyond the link's axis point + 5 cm)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        q0 = Q_HOME + rng.normal(0.0, 0.35, 7)
        links = {link["name"]: np.asarray(link["position_m"]) for link in corrector.fk(q0)["links"]}
        name = rng.choice(["forearm", "wrist_1", "wrist_2", "bracelet", "eef"])
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        half = rng.uniform(0.02, 0.05, 3)
        gap_m = rng.uniform(-0.005, 0.06)
        center = links[name] + direction * (0.05 + np.linalg.norm(half) + gap_m)
        if center[2] < 0.85:  # above the table top
            continue
        req = {
            "scene": {
                "obstacles": [
                    {
                        "id": "cube",
                        "kind": "box",
                        "center_m": center.tolist(),
                        "half_extents_m": half.tolist(),
                        "quat_wxyz": [1, 0, 0, 0],
                    }
                ]
            },
            "q0_rad": q0.tolist(),
            "qd0_rad_s": rng.uniform(-0.3, 0.3, 7).tolist(),
            "q1_rad": (q0 + rng.uniform(-0.2, 0.2, 7)).tolist(),
        }
        reply = json.loads(corrector.correct_json(json.dumps(req)))
        if "error" in reply:
            continue  # a start outside the limits or inside the table: not a correction
        out.append(req)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--requests", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--seed", type=int, default=20261222)
    args = ap.parse_args()
    corrector = ikinqp.Corrector()
    requests = draw_requests(args.requests, args.seed, corrector)
    by_status: dict[str, list[float]] = defaultdict(list)
    for req in requests:
        text = json.dumps(req)
        corrector.correct_json(text)  # warm
        for _ in range(args.repeats):
            reply = json.loads(corrector.correct_json(text))
            by_status[reply["status"]].append(reply["solve_time_us"])
    every = [t for ts in by_status.values() for t in ts]
    print(f"{len(requests)} requests x {args.repeats} (seed {args.seed}), solve time in us")
    print(f"{'reply':<12}{'requests':>9}{'p50':>9}{'p99':>9}{'max':>9}")
    for status, ts in sorted(by_status.items()) + [("all", every)]:
        print(
            f"{status:<12}{len(ts) // args.repeats:>9}{np.percentile(ts, 50):>9.0f}"
            f"{np.percentile(ts, 99):>9.0f}{max(ts):>9.0f}"
        )


if __name__ == "__main__":
    main()
