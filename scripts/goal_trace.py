"""One episode step by step: where the peg goes and what the corrector answers.

`ikq_sim.studies.goal_trace` does the work; `--help` lists the options."""

import sys
from pathlib import Path

from ikq_sim.studies.goal_trace import main

if __name__ == "__main__":
    sys.exit(main(repo=Path(__file__).resolve().parents[1]))
