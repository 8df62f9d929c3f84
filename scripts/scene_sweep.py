"""The certificate on seeded scenes nobody tuned for (results/scene-sweep, results/block-sweep).

`ikq_sim.studies.scene_sweep` does the work; `--help` lists the options."""

import sys
from pathlib import Path

from ikq_sim.studies.scene_sweep import main

if __name__ == "__main__":
    sys.exit(main(repo=Path(__file__).resolve().parents[1]))
