#!/usr/bin/env bash
# What training with the corrector in the loop does (issue 16): the shipped checkpoint fine-tuned
# on Middle for STEPS more learner steps twice, plainly and through ikq_sim.SafetyWrapper
# (`ikq-train --corrected 2`), then each policy evaluated alone and corrected (n = 2) on tuning
# seeds 10000-10029. Middle's block is then no longer unseen in training, so neither policy is
# used for Table I. Results: results/finetune-middle-{plain,corrected} (progress.csv from
# training, the rest from ikq-rollout).
set -euo pipefail
cd "$(dirname "$0")/.."
steps="${STEPS:-3000}"
start=130000  # the shipped checkpoint's steps
for arm in plain corrected; do
  out="runs/finetune-middle-$arm"
  rm -rf "$out" && mkdir -p "$out"
  cp python-sim/src/ikq_sim/policy/reach_sac.zip "$out/latest.zip"
  extra=()
  if [[ "$arm" == corrected ]]; then extra=(--corrected 2); fi
  .venv/bin/ikq-train --scenario middle --steps $((start + steps)) --learner-reward-floor -1 \
    --seed 1 --checkpoint-every 1000 --out "$out" --resume --no-progress "${extra[@]}"
  .venv/bin/ikq-rollout --scenario middle --mode baseline --mode ikinqp-rl --n-points 2 \
    --episodes 30 --seed 10000 --workers 2 --policy "$out/policy.npz" \
    --out "results/finetune-middle-$arm" --no-progress
  cp "$out/progress.csv" "results/finetune-middle-$arm/training_progress.csv"
done
