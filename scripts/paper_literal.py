"""The paper's loop under the literal reading of Algorithm 1's line 8, its lagging motion
unchecked, as the paper ran it (results/tuning-paper-literal; issue 38).

`ikq_sim.studies.paper_literal` does the work; `--help` lists the options."""

import sys
from pathlib import Path

from ikq_sim.studies.paper_literal import main

if __name__ == "__main__":
    sys.exit(main(repo=Path(__file__).resolve().parents[1]))
