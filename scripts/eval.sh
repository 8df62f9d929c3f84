#!/usr/bin/env bash
# The main job: set everything up, then evaluate the shipped policy on the paper's three
# conditions and print the table. EPISODES per condition (default 10; the paper uses 100).
# Corrected mode (ikinqp-rl) arrives with the services; until then this runs the baseline.
set -euo pipefail
cd "$(dirname "$0")/.."
IKQ_EXTRAS="${IKQ_EXTRAS:-test}" bash scripts/setup.sh
episodes="${EPISODES:-10}"
out="runs/eval-$(date +%Y%m%d-%H%M%S)"
.venv/bin/ikq-rollout --mode baseline --episodes "$episodes" --seed 0 --out "$out" \
  --scenario middle --scenario partial-block --scenario far-away "$@"
