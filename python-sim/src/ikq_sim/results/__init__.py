"""The README's results and docs/results.md, generated from the committed runs in `results/`
(`ikq_sim.results.document` lists the parts; `scripts/results.py` calls it)."""
