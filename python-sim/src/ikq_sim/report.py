"""`ikq-report`: a Markdown results table from run directories, beside the paper's numbers.

Reads every `summary.json` below the given directories (`{"cells": [...]}`, as
`ikq-orchestrator run` and `ikq-rollout`, its front, write them), so the published results are
regenerated from runs, never copied by hand.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ikq_sim import summary as run_summary
from ikq_sim.paper import BASELINE_SUCCESS, TABLE1
from ikq_sim.provenance import add_version_flag

# The rows' order: the paper's conditions as its Table I lists them, then the rest.
ORDER = [*TABLE1, "train"]


def load_summaries(dirs: list[Path]) -> list[dict]:
    out = []
    for d in dirs:
        files = [d] if d.is_file() else sorted(d.rglob("summary.json"))
        for f in files:
            doc = run_summary.load(f)
            if not isinstance(doc.get("cells"), list):
                raise ValueError(f"{f}: no `cells` list (not an ikq-orchestrator summary)")
            for s in doc["cells"]:
                s["_source"] = str(f)
                out.append(s)
    order = {name: i for i, name in enumerate(ORDER)}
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
        paper = TABLE1.get(s["scenario"])
        corrected = s["mode"] != "baseline"
        paper_coll = paper and paper["collision" if corrected else "baseline"]
        paper_succ = paper and (paper["success"] if corrected else BASELINE_SUCCESS)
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
    lines += [
        "",
        "Paper: its Table I (`ikq_sim.paper.TABLE1`); the policy alone's task success is its "
        "text's (`BASELINE_SUCCESS`); — where it gives none.",
    ]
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
