#!/usr/bin/env bash
# Soak the whole stack with real episodes (issue 35, REL-5): `ikq-orchestrator run` of Table I's
# three conditions in both modes, EPISODES per cell (default 1000: 6000 episodes, about 30 min at
# full speed here), on WORKERS workers (default 2), embedded (Zenoh peer mode on loopback).
# Every SAMPLE_S seconds (default 60) it records each process's resident memory and open files
# (orchestrator, registry, corrector, workers) and the journal's size. At the end it checks that
# every job was counted once, with no duplicate and no corrected episode colliding or taking an
# uncorrected step, and that no process's resident memory grew by more than MAX_RSS_GROWTH
# (default 0.10; "none" leaves it unchecked, for runs too short to settle) from a quarter of the
# run to its end; it writes results/soak-episodes/{samples.csv,summary.json} (OUT=... elsewhere).
# Release binaries (built here when missing); IKQ_BIN_DIR takes them from there instead (the
# test suite's short soak: tests/test_hardening.py).
#   bash scripts/soak_episodes.sh           EPISODES=20 SAMPLE_S=5 bash scripts/soak_episodes.sh
set -euo pipefail
cd "$(dirname "$0")/.."
episodes="${EPISODES:-1000}"
sample_s="${SAMPLE_S:-60}"
workers="${WORKERS:-2}"
out="${OUT:-results/soak-episodes}"
max_growth="${MAX_RSS_GROWTH:-0.10}"
if [[ "$max_growth" != none ]] && ! python3 -c 'import sys; assert 0 <= float(sys.argv[1]) <= 10' "$max_growth" 2>/dev/null; then
  echo "soak: MAX_RSS_GROWTH must be a fraction in [0, 10] or none, got '$max_growth'" >&2
  exit 2
fi
if [[ -n "${IKQ_BIN_DIR:-}" ]]; then
  bin="$IKQ_BIN_DIR"
else
  bin="${CARGO_TARGET_DIR:-target}/release"
  cargo build --quiet --release -p ikq-obstacle-registry -p ikq-corrector -p ikq-orchestrator
fi
mkdir -p "$out"
run="$(mktemp -d)"
trap 'kill "$orch" 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$run"' EXIT
sed -e "s/^episodes = .*/episodes = $episodes/" -e 's/^name = .*/name = "soak-episodes"/' \
  experiments/table1.toml > "$run/soak.toml"
"$bin/ikq-orchestrator" run --experiment "$run/soak.toml" --workers "$workers" \
  --out "$run/out" --no-progress > "$run/orchestrator.out" 2> "$run/orchestrator.log" &
orch=$!
echo "t_s,process,pid,rss_kib,open_files,journal_bytes" > "$out/samples.csv"
t0=$(date +%s)
sample() {
  local t bytes pid name rss fds
  t=$(( $(date +%s) - t0 ))
  bytes=$(stat -c %s "$run/out/journal.binpb" 2>/dev/null || echo 0)
  for pid in "$orch" $(pgrep -P "$orch" || true); do
    # a process that ends while it is read is left out of this sample
    name=$(tr '\0' ' ' < "/proc/$pid/cmdline" 2>/dev/null |
      awk '{n = $1; sub(".*/", "", n); print (n ~ /python/ ? "worker" : n)}') || continue
    rss=$(awk '/^VmRSS/ {print $2}' "/proc/$pid/status" 2>/dev/null) || continue
    fds=$(ls "/proc/$pid/fd" 2>/dev/null | wc -l)
    [[ -n "$name" && -n "$rss" ]] && echo "$t,$name,$pid,$rss,$fds,$bytes" >> "$out/samples.csv"
  done
  echo "soak: ${t}s, journal ${bytes} bytes" >&2
}
while kill -0 "$orch" 2>/dev/null; do
  sample
  sleep "$sample_s"
done
wait "$orch"
cp "$run/out/summary.json" "$out/run_summary.json"
python3 - "$out" "$max_growth" <<'EOF'
import csv, json, sys
from collections import defaultdict
from pathlib import Path

out = Path(sys.argv[1])
run = json.loads((out / "run_summary.json").read_text())
rows = list(csv.DictReader((out / "samples.csv").open()))
per = defaultdict(list)
for r in rows:
    per[(r["process"], r["pid"])].append(r)
ts = sorted({int(r["t_s"]) for r in rows})
quarter = ts[len(ts) // 4] if ts else 0
processes = {}
for (name, pid), rs in sorted(per.items()):
    rss = [int(r["rss_kib"]) for r in rs]
    after = [int(r["rss_kib"]) for r in rs if int(r["t_s"]) >= quarter]
    fds = [int(r["open_files"]) for r in rs]
    processes[f"{name} {pid}"] = {
        "rss_kib_first": rss[0],
        "rss_kib_after_a_quarter": after[0] if after else None,
        "rss_kib_last": rss[-1],
        "rss_growth_after_a_quarter": (rss[-1] / after[0] - 1) if after else None,
        "open_files_min_max": [min(fds), max(fds)],
        "samples": len(rs),
    }
journal = [(int(r["t_s"]), int(r["journal_bytes"])) for r in rows if r["process"] == "ikq-orchestrator"]
corrected = [c for c in run["cells"] if c["mode"] == "ikinqp-rl"]
growth = {n: p["rss_growth_after_a_quarter"] for n, p in processes.items() if p["rss_growth_after_a_quarter"] is not None}
allowed = None if sys.argv[2] == "none" else float(sys.argv[2])
summary = {
    "episodes": run["run"]["jobs"],
    "counted": run["run"]["counted"],
    "duplicate_results": run["run"]["duplicate_results"],
    "expired_leases": run["run"]["expired_leases"],
    "failed_jobs": len(run.get("failed_jobs", [])),
    "wall_s": run["run"]["wall_s"],
    "corrected_collisions": sum(c["collisions"] for c in corrected),
    "uncorrected_steps": sum(c["uncorrected_steps"] for c in corrected),
    "journal_bytes_per_episode": journal[-1][1] / run["run"]["counted"] if journal else None,
    "journal_bytes_per_s_first_half_second_half": (
        [
            (journal[len(journal) // 2][1] - journal[0][1]) / max(1, journal[len(journal) // 2][0] - journal[0][0]),
            (journal[-1][1] - journal[len(journal) // 2][1]) / max(1, journal[-1][0] - journal[len(journal) // 2][0]),
        ]
        if len(journal) > 2
        else None
    ),
    "rss_growth_after_a_quarter_max": max(growth.values(), default=None),
    "rss_growth_allowed": allowed,
    "processes": processes,
}
(out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
print(json.dumps(summary, indent=2))
ok = summary["counted"] == summary["episodes"] and summary["duplicate_results"] == 0
ok &= summary["corrected_collisions"] == 0 and summary["uncorrected_steps"] == 0
grown = {n: g for n, g in growth.items() if allowed is not None and g > allowed}
if grown:
    print(f"soak: resident memory grew beyond MAX_RSS_GROWTH: {grown}", file=sys.stderr)
    ok = False
sys.exit(0 if ok else 1)
EOF
