"""`ikq-report`: a Markdown results table from run directories, beside the paper's numbers.

Reads every `summary.json` below the given directories (`{"cells": [...]}`, as
`ikq-orchestrator run` and `ikq-rollout`, its front, write them), so the published results are
regenerated from runs, never copied by hand.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ikq_sim.provenance import add_version_flag

# Paper, Table I (100 episodes per cell): baseline collisions; iKinQP-RL collisions and success.
PAPER = {
    "middle": {"baseline_collision": 100, "corrected_collision": 0, "corrected_success": 83},
    "partial-block": {"baseline_collision": 86, "corrected_collision": 0, "corrected_success": 100},
    "far-away": {"baseline_collision": 32, "corrected_collision": 0, "corrected_success": 100},
    "train": {"baseline_collision": None, "corrected_collision": None, "corrected_success": None},
}


def load_summaries(dirs: list[Path]) -> list[dict]:
    out = []
    for d in dirs:
        files = [d] if d.is_file() else sorted(d.rglob("summary.json"))
        for f in files:
            doc = json.loads(f.read_text())
            if not isinstance(doc.get("cells"), list):
                raise ValueError(f"{f}: no `cells` list (not an ikq-orchestrator summary)")
            for s in doc["cells"]:
                s["_source"] = str(f)
                out.append(s)
    order = {name: i for i, name in enumerate(PAPER)}
    return sorted(
        out,
        key=lambda s: (
            s["mode"] != "baseline",
            order.get(s["scenario"], 99),
            s.get("n_points") or 0,
        ),
    )


def fmt_pct(x) -> str:
    return "—" if x is None else f"{x:.0f}"


def table(summaries: list[dict]) -> str:
    lines = [
        "| condition | mode | n | episodes | collision % (ours) | collision % (paper) |"
        " task success % (ours) | task success % (paper) | closest distance (m) | source |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for s in summaries:
        paper = PAPER.get(s["scenario"], {})
        corrected = s["mode"] != "baseline"
        paper_coll = paper.get("corrected_collision" if corrected else "baseline_collision")
        paper_succ = paper.get("corrected_success") if corrected else None
        if not corrected and s["scenario"] != "train":
            paper_succ = 100  # the paper's policy alone reached the target in every episode
        cells = [
            s["scenario"],
            s["mode"],
            str(s.get("n_points") or "—"),
            str(s["episodes"]),
            f"{100 * s['collision_rate']:.0f}",
            fmt_pct(paper_coll),
            f"{100 * s['success_rate']:.0f}",
            fmt_pct(paper_succ),
            f"{s['min_distance_m']:.4f}",
            f"`{s['_source']}`",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="ikq-report", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_version_flag(ap)
    ap.add_argument("runs", nargs="+", type=Path, help="run directories or summary.json files")
    args = ap.parse_args(argv)
    try:
        summaries = load_summaries(args.runs)
    except (ValueError, OSError) as e:  # json.JSONDecodeError is a ValueError
        print(f"ikq-report: {e}", file=sys.stderr)
        return 2
    if not summaries:
        print("ikq-report: no summary.json found", file=sys.stderr)
        return 2
    print(table(summaries), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
