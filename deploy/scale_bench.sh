#!/usr/bin/env bash
# How evaluation scales with workers on this machine: the same small experiment
# (tests/fixtures/compose/small.toml, EPISODES per cell, default 6) through the compose stack
# with 1, 2 and 3 workers. Each run's results are copied to results/compose-scale-<k>/
# (summary.json with the orchestrator's wall time), which scripts/results.py turns into the
# scaling table in docs/results.md.
#   bash deploy/scale_bench.sh            (needs the images: bash deploy/images/build.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
work="$(mktemp -d /var/tmp/ikq-scale.XXXXXX)"
python3 deploy/zenoh/make_secrets.py "$work/secrets" --path /etc/ikq/zenoh/secrets > /dev/null
export IKQ_SECRETS="$work/secrets" IKQ_RESULTS="$work/results" IKQ_ROUTER_PORT=0
export IKQ_EXPERIMENTS="$PWD/tests/fixtures/compose" IKQ_EXPERIMENT=small.toml
export IKQ_EPISODES="${EPISODES:-6}"
compose=(docker-compose -f deploy/compose.yaml -p ikqscale)
trap '"${compose[@]}" down -v --timeout 5 > /dev/null 2>&1 || true' EXIT
for k in ${WORKERS_LIST:-1 2 3}; do
  "${compose[@]}" down -v --timeout 5 > /dev/null 2>&1 || true
  echo "scale_bench: $k worker(s)"
  IKQ_RUN="scale-$k" "${compose[@]}" up -d --scale "worker=$k" > /dev/null 2>&1
  orchestrator="$("${compose[@]}" ps -q orchestrator)"
  code="$(docker wait "$orchestrator")"
  [[ "$code" == 0 ]] || { docker logs "$orchestrator" | tail -20; exit 1; }
  mkdir -p "results/compose-scale-$k"
  cp "$IKQ_RESULTS/scale-$k/"{summary.json,episodes.csv,table.md,experiment.toml} \
    "results/compose-scale-$k/"
  python3 -c "import json,sys; r=json.load(open(sys.argv[1]))['run']; print(f\"scale_bench: {r['counted']} episodes in {r['wall_s']:.1f} s on {r['workers']} workers\")" \
    "results/compose-scale-$k/summary.json"
done
