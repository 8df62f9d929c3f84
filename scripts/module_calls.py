"""N calls of `ikinqp.Corrector.correct` on the worked example (numpy arrays in), obstacles as
dicts (`dicts`) or as a prepared `ikinqp.Scene` (`scene`), for counting what a call costs
outside the solve with callgrind (deterministic, where wall time on a shared machine is not):

    valgrind --tool=callgrind --callgrind-out-file=/tmp/cg.N .venv/bin/python \\
        scripts/module_calls.py scene 1000
    callgrind_annotate --inclusive=yes /tmp/cg.N | grep -E "correct_until|__pymethod_correct__"

Per call: (total of N calls − total of 0 calls) / N; the solve is `correct_until`'s inclusive
count / (N + 1) (one warm-up call), the extension's `__pymethod_correct__`'s minus that."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import ikinqp
import numpy as np

REPO = Path(__file__).resolve().parents[1]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("obstacles", choices=("dicts", "scene"))
    ap.add_argument("calls", type=int)
    args = ap.parse_args(argv)
    req = json.loads((REPO / "tests" / "fixtures" / "solve_request.json").read_text())
    c = ikinqp.Corrector()
    dicts = req["scene"]["obstacles"]
    obstacles = ikinqp.Scene(dicts) if args.obstacles == "scene" else dicts
    arrays = [np.asarray(req[k], dtype=np.float64) for k in ("q0_rad", "qd0_rad_s", "q1_rad")]
    c.correct(*arrays, dicts)  # warm-up: both paths make one call before the counted ones
    for _ in range(args.calls):
        c.correct(*arrays, obstacles)


if __name__ == "__main__":
    main()
