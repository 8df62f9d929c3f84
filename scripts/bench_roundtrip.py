"""The correction round trip, Python worker -> `ikq-corrector serve` -> worker, over Zenoh.

`ikq_sim.bench.roundtrip` does the work; `--help` lists the options."""

import sys
from pathlib import Path

from ikq_sim.bench.roundtrip import main

if __name__ == "__main__":
    sys.exit(main(repo=Path(__file__).resolve().parents[1]))
