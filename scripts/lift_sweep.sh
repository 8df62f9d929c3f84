#!/usr/bin/env bash
# The README's stock-Lift figures: examples/lift.py for five arms x seeds 0-4, in joint space and
# in task space (OSC_POSE deltas, pose proposals), alone and corrected; one line per run, then a
# summary per space: runs that touched anything, and MuJoCo's closest distance over the corrected
# runs. About 6 s a run on this machine (50 runs).
#     bash scripts/lift_sweep.sh
set -euo pipefail
cd "$(dirname "$0")/.."
out=$(mktemp)
trap 'rm -f "$out"' EXIT
for space in "" "--task-space"; do
  for robot in Panda UR5e Kinova3 Sawyer IIWA; do
    for seed in 0 1 2 3 4; do
      .venv/bin/python examples/lift.py --robot "$robot" --seed "$seed" $space 2>/dev/null \
        | grep '^lift' | tee -a "$out" || true
    done
  done
done
python3 - "$out" <<'PY'
import re, sys
rows = open(sys.argv[1]).read().splitlines()
for space in ("joint space", "task space"):
    mine = [r for r in rows if ("task space" in r) == (space == "task space")]
    for how in ("alone", "corrected"):
        runs = [r for r in mine if f" {how}:" in r]
        touched = sum("touched=[]" not in r for r in runs)
        closest = min(float(re.search(r"closest=(-?[\d.]+)", r).group(1)) for r in runs)
        print(f"{space}, {how}: {touched} of {len(runs)} runs touched; closest {closest:.4f} m")
PY
