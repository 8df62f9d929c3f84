"""Run your own policy through the whole system: `ikq-rollout` starts the registry, the
corrector and a worker on loopback, and the worker imports the policy `random_policy:make`
(this directory on PYTHONPATH). Baseline and corrected, on the Middle condition (or any
scenario: `--scenario panda-middle` runs it on the Panda, whose requests the corrector answers
with the Panda's model).

    .venv/bin/python examples/own_policy.py --episodes 5
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ikq_sim import rollout

HERE = Path(__file__).resolve().parent


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--scenario", default="middle")
    p.add_argument("--out", type=Path, default=Path("runs/example-own-policy"))
    args = p.parse_args(argv)
    # The worker is a child process: it finds the policy's module through PYTHONPATH.
    os.environ["PYTHONPATH"] = os.pathsep.join(
        [str(HERE), *filter(None, [os.environ.get("PYTHONPATH")])]
    )
    return rollout.main(
        [
            "--scenario", args.scenario,
            "--mode", "baseline",
            "--mode", "ikinqp-rl",
            "--n-points", "2",
            "--policy", "random_policy:make",
            "--episodes", str(args.episodes),
            "--out", str(args.out),
            "--no-progress",
        ]
    )  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
