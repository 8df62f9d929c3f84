"""iKinQP beside mink on the same contact-rich scenes (run by scripts/bench_vs_mink.sh).

`ikq_sim.bench.mink` does the work; `--help` lists the options."""

import sys
from pathlib import Path

# .venv-mink has no ikq_sim installed: the checkout's package, for its MuJoCo distance guards
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python-sim" / "src"))
from ikq_sim.bench.mink import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(repo=Path(__file__).resolve().parents[1]))
