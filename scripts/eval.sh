#!/usr/bin/env bash
# The main job: set everything up, then run the paper's Table I on this machine with
# ikq-orchestrator (registry, corrector and WORKERS workers over Zenoh on loopback), the shipped
# policy, 3 conditions x {baseline, ikinqp-rl in the paper's configuration}, EPISODES per cell
# (default 10; the paper and experiments/table1-paper.toml use 100: EPISODES=100).
# EXPERIMENT=experiments/table1.toml runs our own configuration instead. Prints the table, and beside it the paper's;
# writes the appendix-style plots (ikq-plot) into the run directory.
# Extra arguments go to `ikq-orchestrator run` (e.g. --out DIR).
set -euo pipefail
cd "$(dirname "$0")/.."
IKQ_EXTRAS="${IKQ_EXTRAS:-test}" IKQ_PROFILE=release bash scripts/setup.sh
target="${CARGO_TARGET_DIR:-$PWD/target}"
experiment="${EXPERIMENT:-experiments/table1-paper.toml}"
out="runs/$(basename "$experiment" .toml)-$(date -u +%Y%m%d-%H%M%S)"
"$target/release/ikq-orchestrator" run --experiment "$experiment" \
  --episodes "${EPISODES:-10}" --workers "${WORKERS:-2}" --out "$out" "$@"
echo
.venv/bin/ikq-report "$out" | tee "$out/paper-comparison.md"
.venv/bin/ikq-plot "$out" > /dev/null && echo "eval: figures in $out (closest_distance.png, rates.png)"
