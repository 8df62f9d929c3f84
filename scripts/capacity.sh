#!/usr/bin/env bash
# Capacity of the services under simulated workers (issue 15): starts ikq-registry and
# REPLICAS ikq-corrector serve (release builds) on loopback and runs ikq-loadgen against them,
# stepping the simulated workers up (WORKERS, default 1,2,4,8,16,32,64; SECONDS_PER_STEP,
# default 5). Writes results/capacity/replicas-<REPLICAS>.{json,md} (OUT=... elsewhere).
# ORCHESTRATOR=1: instead, an ikq-orchestrator serving a 60 000-episode experiment, loaded with
# back-to-back leases and results (results/capacity/orchestrator.{json,md}).
# On this 2-core machine the load generator shares the cores with the services.
set -euo pipefail
cd "$(dirname "$0")/.."
replicas="${REPLICAS:-1}"
out="${OUT:-results/capacity}"
bin="${CARGO_TARGET_DIR:-target}/release"
cargo build --quiet --release -p ikq-obstacle-registry -p ikq-corrector -p ikq-loadgen \
  -p ikq-orchestrator
mkdir -p "$out"
port="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
hub="tcp/127.0.0.1:$port"
logs="$(mktemp -d)"
pids=()
trap 'kill "${pids[@]}" 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$logs"' EXIT
"$bin/ikq-registry" --listen "$hub" 2> "$logs/registry.log" &
pids+=($!)
for i in $(seq 1 "$replicas"); do
  "$bin/ikq-corrector" serve --connect "$hub" --listen tcp/127.0.0.1:0 2> "$logs/corrector-$i.log" &
  pids+=($!)
done
name="replicas-$replicas"
extra=()
if [[ "${ORCHESTRATOR:-0}" == "1" ]]; then
  printf 'name = "capacity"\nepisodes = 60000\nmodes = ["baseline"]\nscenarios = ["train"]\n' \
    > "$logs/capacity.toml"
  "$bin/ikq-orchestrator" serve --experiment "$logs/capacity.toml" --run capacity \
    --out "$logs/run" --no-progress --connect "$hub" --listen tcp/127.0.0.1:0 \
    > "$logs/orchestrator.out" 2> "$logs/orchestrator.log" &
  pids+=($!)
  name="orchestrator"
  extra=(--orchestrator-run capacity)
fi
sleep 2
"$bin/ikq-loadgen" --connect "$hub" --listen tcp/127.0.0.1:0 \
  --workers "${WORKERS:-1,2,4,8,16,32,64}" --seconds "${SECONDS_PER_STEP:-5}" "${extra[@]}" \
  --out "$out/$name.json" | tee "$out/$name.md"
