#!/usr/bin/env bash
# Capacity of the services under simulated workers (issue 15): starts ikq-registry and
# REPLICAS ikq-corrector serve (release builds) on loopback and runs ikq-loadgen against them,
# stepping the simulated workers up (WORKERS, default 1,2,4,8,16,32,64; SECONDS_PER_STEP,
# default 5). Writes results/capacity/replicas-<REPLICAS>.{json,md} (OUT=... elsewhere).
# ORCHESTRATOR=1: instead, an ikq-orchestrator serving a 60 000-episode experiment, loaded with
# back-to-back leases and results (results/capacity/orchestrator.{json,md}).
# ROUTER=1: every process is a Zenoh client of one zenohd (deploy/zenoh/zenohd.sh builds it
# once) instead of a loopback peer, so all traffic crosses the router, as across machines
# (results/capacity/router-replicas-<REPLICAS>.{json,md}).
# On this 2-core machine the load generator shares the cores with the services.
set -euo pipefail
cd "$(dirname "$0")/.."
replicas="${REPLICAS:-1}"
out="${OUT:-results/capacity}"
bin="${CARGO_TARGET_DIR:-target}/release"
cargo build --quiet --release -p ikq-obstacle-registry -p ikq-corrector -p ikq-loadgen \
  -p ikq-orchestrator
mkdir -p "$out"
# how each process joins: the registry is the hub peers connect to, or all are a router's clients
source scripts/loopback.sh
name="replicas-$replicas"
if [[ "${ROUTER:-0}" == "1" ]]; then
  zenohd="$(bash deploy/zenoh/zenohd.sh)"
  "$zenohd" --listen "$hub" --no-multicast-scouting 2> "$logs/zenohd.log" &
  pids+=($!)
  sleep 1
  join=(--mode client --connect "$hub")
  "$bin/ikq-registry" "${join[@]}" 2> "$logs/registry.log" &
  name="router-replicas-$replicas"
else
  "$bin/ikq-registry" --listen "$hub" 2> "$logs/registry.log" &
fi
pids+=($!)
for i in $(seq 1 "$replicas"); do
  "$bin/ikq-corrector" serve "${join[@]}" 2> "$logs/corrector-$i.log" &
  pids+=($!)
done
extra=()
if [[ "${ORCHESTRATOR:-0}" == "1" ]]; then
  printf 'name = "capacity"\nepisodes = 60000\nmodes = ["baseline"]\nscenarios = ["train"]\n' \
    > "$logs/capacity.toml"
  "$bin/ikq-orchestrator" serve --experiment "$logs/capacity.toml" --run capacity \
    --out "$logs/run" --no-progress "${join[@]}" \
    > "$logs/orchestrator.out" 2> "$logs/orchestrator.log" &
  pids+=($!)
  name="${name/replicas-$replicas/orchestrator}"
  extra=(--orchestrator-run capacity)
fi
sleep 2
"$bin/ikq-loadgen" "${join[@]}" \
  --workers "${WORKERS:-1,2,4,8,16,32,64}" --seconds "${SECONDS_PER_STEP:-5}" "${extra[@]}" \
  --out "$out/$name.json" | tee "$out/$name.md"
