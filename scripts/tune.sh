#!/usr/bin/env bash
# The tuning runs behind experiments/table1.toml's choices: tuning seeds 10000-10029 of the three
# test conditions, corrected only, never the evaluation seeds 0-99. First n at the paper's clip
# (experiments/tuning-n.toml), then the proposal clip at the n that run favours. Each run's
# directory keeps the experiment it ran (experiment.toml). The committed runs are results/tuning-*;
# a rerun writes runs/tuning-* and `scripts/compare_runs.py results/tuning-n runs/tuning-n` (and
# so on) checks it episode for episode.
#   bash scripts/tune.sh            # ~17 min on this 2-core machine
set -euo pipefail
cd "$(dirname "$0")/.."
ORCH=${IKQ_ORCHESTRATOR_BIN:-target/release/ikq-orchestrator}
OUT=${OUT:-runs}
"$ORCH" run --experiment experiments/tuning-n.toml --workers 2 --out "$OUT/tuning-n"
for clip in 0.1 0.3 0.5; do
  .venv/bin/ikq-rollout --scenario middle --scenario partial-block --scenario far-away \
    --mode ikinqp-rl --n-points 2 --param action_clip_rad="$clip" \
    --episodes 30 --seed 10000 --workers 2 --no-progress --out "$OUT/tuning-clip-$clip"
done
