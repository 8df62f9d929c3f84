"""Calibrate the shipped conditions on the baseline's obstacle-free paths (results/calibration;
`--check` in CI).

`ikq_sim.studies.calibration` does the work; `--help` lists the options."""

import sys
from pathlib import Path

from ikq_sim.studies.calibration import main

if __name__ == "__main__":
    sys.exit(main(repo=Path(__file__).resolve().parents[1]))
