"""Studies behind docs/results.md that are not orchestrator runs (the calibration of the
conditions, the unseen-scene sweeps, the causes of the paper's gap, a step-by-step trace), each a
`main` that `scripts/` calls."""

from __future__ import annotations

import json
from pathlib import Path


def write(out: Path, summary: dict, table: str) -> None:
    """A study's `summary.json` and `table.md` into `out` (made if need be); the table printed."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    (out / "table.md").write_text(table)
    print(table)
