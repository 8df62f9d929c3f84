"""One change at a time against the paper's loop, no obstacle (results/causes).

`ikq_sim.studies.causes` does the work; `--help` lists the options."""

import sys
from pathlib import Path

from ikq_sim.studies.causes import main

if __name__ == "__main__":
    sys.exit(main(repo=Path(__file__).resolve().parents[1]))
