#!/usr/bin/env bash
# The main job: set everything up, then evaluate the shipped policy on the paper's three
# conditions, alone (baseline) and corrected by iKinQP (ikinqp-rl, Algorithm 1 against a local
# ikq-corrector), and print the table beside the paper's. EPISODES per cell (default 10; the
# paper uses 100). Extra arguments go to both ikq-rollout calls.
set -euo pipefail
cd "$(dirname "$0")/.."
IKQ_EXTRAS="${IKQ_EXTRAS:-test}" IKQ_PROFILE=release bash scripts/setup.sh
episodes="${EPISODES:-10}"
out="runs/eval-$(date +%Y%m%d-%H%M%S)"
for mode in baseline ikinqp-rl; do
  IKQ_CORRECTOR_BIN="${CARGO_TARGET_DIR:-$PWD/target}/release/ikq-corrector" \
    .venv/bin/ikq-rollout --mode "$mode" --episodes "$episodes" --seed 0 --out "$out/$mode" \
    --scenario middle --scenario partial-block --scenario far-away "$@" > /dev/null
done
.venv/bin/ikq-report "$out" | tee "$out/table.md"
echo "eval: results in $out"
