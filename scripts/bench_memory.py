"""Peak memory of every process of a local run: `ikq-orchestrator run` on an experiment, with
each child's peak resident set (VmHWM, read from /proc every 0.2 s while it lives) reported by
program. Linux only.

    .venv/bin/python scripts/bench_memory.py                       # Table I, 5 episodes per cell
    .venv/bin/python scripts/bench_memory.py --experiment experiments/n-sweep.toml --episodes 2

Targets (issue 15): the corrector ≤ 100 MB, a worker ≤ 700 MB.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PROGRAMS = ("ikq-orchestrator", "ikq-registry", "ikq-corrector", "ikq-worker")
TARGETS_MB = {"ikq-corrector": 100, "ikq-worker": 700}


def children(pid: int) -> list[int]:
    """Every descendant of pid (from /proc/<pid>/task/*/children)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            try:
                kids = [int(k) for k in (task / "children").read_text().split()]
            except OSError:
                continue
            out += kids
            todo += kids
    return out


def program(pid: int) -> str | None:
    """Which of PROGRAMS a process runs (the worker is a Python script), or None."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return None
    for arg in argv[:3]:
        name = Path(arg.decode(errors="replace")).name
        if name in PROGRAMS:
            return name
    return None


def peak_kb(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--experiment", type=Path, default=REPO / "experiments" / "table1.toml")
    ap.add_argument("--episodes", type=int, default=5, help="episodes per cell")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--bin", type=Path, default=REPO / "target" / "release" / "ikq-orchestrator")
    args = ap.parse_args(argv)
    out = Path(tempfile.mkdtemp(prefix="ikq-memory-")) / "run"
    cmd = [str(args.bin), "run", "--experiment", str(args.experiment), "--episodes"]
    cmd += [str(args.episodes), "--workers", str(args.workers), "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    peaks: dict[int, tuple[str, int]] = {}
    t0 = time.monotonic()
    while proc.poll() is None:
        for pid in [proc.pid, *children(proc.pid)]:
            name = program(pid)
            kb = peak_kb(pid)
            if name and kb:
                peaks[pid] = (name, max(kb, peaks.get(pid, (name, 0))[1]))
        time.sleep(0.2)
    stderr = proc.stderr.read().decode(errors="replace")
    if proc.returncode != 0:
        print(stderr[-3000:], file=sys.stderr)
        return proc.returncode
    print(
        f"bench_memory: {args.experiment.name}, {args.episodes} episodes per cell, "
        f"{args.workers} workers, {time.monotonic() - t0:.0f} s; results in {out}"
    )
    print("| program | processes | peak resident (MB), each | target |")
    print("|---|---:|---|---|")
    by_program: dict[str, list[int]] = {}
    for name, kb in peaks.values():
        by_program.setdefault(name, []).append(kb)
    failed = False
    for name in PROGRAMS:
        kbs = sorted(by_program.get(name, []))
        mb = [k / 1024 for k in kbs]
        target = TARGETS_MB.get(name)
        failed |= bool(target and mb and max(mb) > target)
        print(
            f"| {name} | {len(kbs)} | {', '.join(f'{m:.0f}' for m in mb)} | "
            + (f"≤ {target} MB" if target else "")
            + " |"
        )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
