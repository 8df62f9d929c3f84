"""Where an episode's wall time goes, beside the bare simulator, measured in one run.

`ikq_sim.bench.episode` does the work; `--help` lists the options."""

import sys

from ikq_sim.bench.episode import main

if __name__ == "__main__":
    sys.exit(main())
