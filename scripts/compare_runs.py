"""Whether two runs of the same experiment gave the same episodes: every `episodes.csv` field of
every job, except the wall-clock ones (which worker ran it, how long it took, how long it waited
for corrections). Exit status 1 on any difference.

    .venv/bin/python scripts/compare_runs.py results/table1-paper runs/table1-paper-rerun
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

WALL_CLOCK_FIELDS = frozenset({"worker", "wall_s", "corrector_wait_s"})


def episodes(run: Path) -> dict[str, dict]:
    with (run / "episodes.csv").open() as f:
        return {r["job_id"]: r for r in csv.DictReader(f)}


def differences(a: dict[str, dict], b: dict[str, dict]) -> list[str]:
    out = [f"{job}: only in the first run" for job in sorted(a.keys() - b.keys())]
    out += [f"{job}: only in the second run" for job in sorted(b.keys() - a.keys())]
    for job in sorted(a.keys() & b.keys()):
        for field, value in a[job].items():
            if field not in WALL_CLOCK_FIELDS and b[job].get(field) != value:
                out.append(f"{job}.{field}: {value} vs {b[job].get(field)}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("first", type=Path, help="a run directory with episodes.csv")
    ap.add_argument("second", type=Path, help="another run of the same experiment")
    args = ap.parse_args(argv)
    a, b = episodes(args.first), episodes(args.second)
    diff = differences(a, b)
    moved = sum(
        a[j]["worker"].rsplit("-", 1)[-1] != b[j]["worker"].rsplit("-", 1)[-1] for j in a if j in b
    )
    for line in diff[:50]:
        print(line)
    print(
        f"compare_runs: {len(a)} and {len(b)} episodes, {len(diff)} differences outside "
        f"{sorted(WALL_CLOCK_FIELDS)}; {moved} episodes ran on the other worker"
    )
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
