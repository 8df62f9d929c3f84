#!/usr/bin/env bash
# Issue 14, the policy's precision in the paper's loop: the shipped checkpoint (130 000 steps)
# trained on for STEPS more learner steps on the obstacle-free `train` scenario with every action
# run through the paper's configuration (`ikq-train --corrected 7`: n = 7 of 11 points, t1 0.5 s,
# dt 0.05 s, clip 0.2 rad, buffer 0.015 m, the robot's defaults), with the third training
# segment's settings (reward floor -1, 30 % of starts on the way to the goal); then evaluated
# corrected at n = 7 on tuning seeds 10000-10029 of train and the three conditions (never
# evaluation seeds). Results: results/tuning-paper-loop-policy (progress.csv from training, the
# rest from ikq-rollout); the shipped policy the same way: results/tuning-paper-loop-shipped.
set -euo pipefail
cd "$(dirname "$0")/.."
steps="${STEPS:-20000}"
start=130000 # the shipped checkpoint's steps
out=runs/paper-loop
rm -rf "$out" && mkdir -p "$out"
cp python-sim/src/ikq_sim/policy/reach_sac.zip "$out/latest.zip"
.venv/bin/ikq-train --scenario train --steps $((start + steps)) --learner-reward-floor -1 \
  --goal-start-prob 0.3 --seed 1 --checkpoint-every 1000 --out "$out" --resume --no-progress \
  --corrected 7
res=results/tuning-paper-loop-policy
.venv/bin/ikq-rollout --scenario train --scenario middle --scenario partial-block \
  --scenario far-away --modes ikinqp-rl --n-points 7 --episodes 30 --seed 10000 --workers 2 \
  --policy "$out/policy.npz" --out "$res" --no-progress
cp "$out/progress.csv" "$res/training_progress.csv"
cp "$out/policy.npz" "$res/policy.npz"
.venv/bin/ikq-rollout --scenario train --scenario middle --scenario partial-block \
  --scenario far-away --modes ikinqp-rl --n-points 7 --episodes 30 --seed 10000 --workers 2 \
  --out results/tuning-paper-loop-shipped --no-progress
