"""Benchmarks behind docs/results.md and docs/corrector.md (beside mink, the round trip), each a
`main` that `scripts/` calls."""
