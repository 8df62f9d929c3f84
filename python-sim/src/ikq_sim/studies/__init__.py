"""Studies behind docs/results.md that are not orchestrator runs (the calibration of the
conditions, the unseen-scene sweeps, the causes of the paper's gap, a step-by-step trace), each a
`main` that `scripts/` calls."""
