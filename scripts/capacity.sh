#!/usr/bin/env bash
# Capacity of the services under simulated workers (issue 15): starts ikq-registry and
# REPLICAS ikq-corrector serve (release builds) on loopback and runs ikq-loadgen against them,
# stepping the simulated workers up (WORKERS, default 1,2,4,8,16,32,64; SECONDS per step,
# default 5). Writes results/capacity/replicas-<REPLICAS>.{json,md} (OUT=... elsewhere).
# On this 2-core machine the load generator shares the cores with the services.
set -euo pipefail
cd "$(dirname "$0")/.."
replicas="${REPLICAS:-1}"
out="${OUT:-results/capacity}"
bin="${CARGO_TARGET_DIR:-target}/release"
cargo build --quiet --release -p ikq-obstacle-registry -p ikq-corrector -p ikq-loadgen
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
sleep 2
"$bin/ikq-loadgen" --connect "$hub" --listen tcp/127.0.0.1:0 \
  --workers "${WORKERS:-1,2,4,8,16,32,64}" --seconds "${SECONDS_PER_STEP:-5}" \
  --out "$out/replicas-$replicas.json" | tee "$out/replicas-$replicas.md"
