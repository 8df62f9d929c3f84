#!/usr/bin/env bash
# Train the Panda's reach policy (issue 16), one segment with the settings the Kinova's policy
# reached in its third: the reward floor, the learner's goal value (on by default), starts on
# the way to a configuration inside the reward termination (30 %), and joint 1 offset towards
# the goal (the Panda's joint 1 turns the other way from the Kinova's: U(0, 1.2) rad where the
# Kinova's was U(-1.2, 0)). STEPS (default 120000: the shipped checkpoint; the run that made it
# was started for 130000 and stopped after 120000, whose policy passed the check below) learner
# steps into OUT (default runs/train-panda); then the policy alone on panda-train tuning seeds
# 30000-30049 (the shipped one: results/tuning-panda-policy). Ship a checkpoint with
#   cp OUT/policy.npz python-sim/src/ikq_sim/policy/panda_reach_sac.npz
#   cp OUT/latest.zip python-sim/src/ikq_sim/policy/panda_reach_sac.zip
# Progress (success, ended at the termination, return over the last 50 training episodes) in
# OUT/progress.csv; RESUME=1 continues OUT's checkpoint (model and replay buffer).
set -euo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-runs/train-panda}"
resume=()
if [[ "${RESUME:-0}" == "1" ]]; then resume=(--resume); fi
.venv/bin/ikq-train --scenario panda-train --steps "${STEPS:-120000}" --learner-reward-floor -1 \
  --goal-start-prob 0.3 --start-offset-rad 0 1.2 --out "$out" --no-progress "${resume[@]}"
.venv/bin/ikq-rollout --scenario panda-train --modes baseline --episodes 50 --seed 30000 \
  --workers 2 --policy "$out/policy.npz" --out "$out/tuning-30000" --no-progress
