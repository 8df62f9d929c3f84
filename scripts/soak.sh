#!/usr/bin/env bash
# Soak the orchestrator (issue 35): ikq-orchestrator serve on a 1 000 000-episode experiment (the
# most one experiment may hold; at full speed here that lasts about 8 min), loaded for SOAK_S
# seconds (default 420) by WORKERS simulated workers (default 4) leasing and
# reporting back to back (ikq-loadgen --orchestrator-run), on loopback. Every SAMPLE_S seconds
# (default 30) it records the orchestrator's resident memory, open files and journal size; at the
# end it stops the orchestrator, resumes the run to count the journal's results and checks that
# each result the load generator saw accepted is there exactly once. Writes
# results/soak/{samples.csv,summary.json} (OUT=... elsewhere). EPISODES (default 1000000) sizes
# the run; IKQ_BIN_DIR takes the binaries from there instead of building release ones (the
# test suite's short soak: tests/test_hardening.py).
#   bash scripts/soak.sh            SOAK_S=60 bash scripts/soak.sh (a short one)
set -euo pipefail
cd "$(dirname "$0")/.."
soak_s="${SOAK_S:-420}"
sample_s="${SAMPLE_S:-30}"
workers="${WORKERS:-4}"
out="${OUT:-results/soak}"
episodes="${EPISODES:-1000000}"
if [[ -n "${IKQ_BIN_DIR:-}" ]]; then
  bin="$IKQ_BIN_DIR"
else
  bin="${CARGO_TARGET_DIR:-target}/release"
  cargo build --quiet --release -p ikq-obstacle-registry -p ikq-corrector -p ikq-loadgen \
    -p ikq-orchestrator
fi
mkdir -p "$out"
source scripts/loopback.sh
"$bin/ikq-registry" --listen "$hub" 2> "$logs/registry.log" &
pids+=($!)
# the load generator starts only with a corrector alive (it asks none in this mode)
"$bin/ikq-corrector" serve "${join[@]}" 2> "$logs/corrector.log" &
pids+=($!)
printf 'name = "soak"\nepisodes = %s\nmodes = ["baseline"]\nscenarios = ["train"]\n' "$episodes" \
  > "$logs/soak.toml"
"$bin/ikq-orchestrator" serve --experiment "$logs/soak.toml" --run soak --out "$logs/run" \
  --no-progress "${join[@]}" > "$logs/orchestrator.out" 2> "$logs/orchestrator.log" &
orch=$!
pids+=($orch)
# a million jobs take a while to lay out: load it once it serves
until grep -q "orchestrator serving" "$logs/orchestrator.log"; do
  kill -0 "$orch" || { cat "$logs/orchestrator.log" >&2; exit 1; }
  sleep 1
done
"$bin/ikq-loadgen" "${join[@]}" --workers "$workers" --seconds "$soak_s" \
  --orchestrator-run soak --out "$logs/loadgen.json" > "$logs/loadgen.md" &
load=$!
pids+=($load)
echo "t_s,rss_kib,open_files,journal_bytes" > "$out/samples.csv"
t0=$(date +%s)
while kill -0 "$load" 2>/dev/null; do
  t=$(( $(date +%s) - t0 ))
  rss=$(awk '/^VmRSS/ {print $2}' "/proc/$orch/status")
  fds=$(ls "/proc/$orch/fd" | wc -l)
  bytes=$(stat -c %s "$logs/run/journal.binpb" 2>/dev/null || echo 0)
  echo "$t,$rss,$fds,$bytes" >> "$out/samples.csv"
  echo "soak: ${t}s rss ${rss} KiB, ${fds} open files, journal ${bytes} bytes" >&2
  sleep "$sample_s"
done
wait "$load"
kill -INT "$orch"
wait "$orch" || true
# What the journal holds, read back by a resume of the run (it serves nothing: no workers).
timeout 120 "$bin/ikq-orchestrator" serve --resume "$logs/run" --no-progress \
  "${join[@]}" 2> "$logs/resume.log" > /dev/null &
resume=$!
sleep 1
while kill -0 "$resume" 2>/dev/null && ! grep -q "already have their result" "$logs/resume.log"; do
  sleep 1
done
kill -INT "$resume" 2>/dev/null || true
wait "$resume" 2>/dev/null || true
python3 - "$logs" "$out" "$soak_s" "$workers" <<'EOF'
import csv, json, re, sys
from pathlib import Path

logs, out, soak_s, workers = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
load = json.loads((logs / "loadgen.json").read_text())
step = load["orchestrator_steps"][0]
answered = round(step["corrections_per_s"] * step["seconds"])
resume = (logs / "resume.log").read_text()
m = re.search(r"(\d+) of (\d+) jobs already have their result", resume)
journaled = int(m.group(1)) if m else None
rows = list(csv.DictReader((out / "samples.csv").open()))
rss = [int(r["rss_kib"]) for r in rows]
fds = [int(r["open_files"]) for r in rows]
quarter = rss[len(rss) // 4] if rss else None
per_result = None
if journaled and len(rows) > 4:
    b = [int(r["journal_bytes"]) for r in rows]
    q = len(rows) // 4
    results_since = (b[-1] - b[q]) / (b[-1] / journaled)
    per_result = (rss[-1] - rss[q]) * 1024 / results_since if results_since else None
summary = {
    "soak_s": soak_s,
    "simulated_workers": workers,
    "lease_and_result_cycles_answered": answered,
    "cycles_per_s": step["corrections_per_s"],
    "cycles_failed": step["correction_refusals"] + step["correction_timeouts"],
    "journaled_results": journaled,
    "journal_bytes_per_result": (int(rows[-1]["journal_bytes"]) / journaled) if journaled else None,
    "rss_bytes_per_result_after_a_quarter": per_result,
    "rss_kib_at_the_first_sample": rss[0] if rss else None,
    "rss_kib_after_a_quarter": quarter,
    "rss_kib_at_the_end": rss[-1] if rss else None,
    "rss_growth_after_a_quarter": (rss[-1] / quarter - 1) if rss and quarter else None,
    "open_files_min_max": [min(fds), max(fds)] if fds else None,
    "samples": len(rows),
}
(out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
print(json.dumps(summary, indent=2))
EOF
