"""Regenerate the results from the committed run directories in `results/` (each written by
`ikq-orchestrator run --out results/<name>` from an experiment file in `experiments/`), so no
number in them is copied by hand: the README's headline table and the whole of
docs/results.md between their markers (`ikq_sim.results.document`). CI runs `--check`.

    .venv/bin/python scripts/results.py           # rewrite both between the markers
    .venv/bin/python scripts/results.py --check   # exit 1 if either is not what it would write
"""

import sys
from pathlib import Path

from ikq_sim.results.document import main

if __name__ == "__main__":
    sys.exit(main(repo=Path(__file__).resolve().parents[1]))
