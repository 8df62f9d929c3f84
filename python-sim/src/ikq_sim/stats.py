"""The statistics every table shows, defined once (Rust's twin: `ikq_common::stats`): the
percentile is numpy's default (linear interpolation between the closest ranks), the interval of
a rate is Wilson's score interval at 95 %."""

from __future__ import annotations

import math

import numpy as np

Z95 = 1.959963984540054


def percentile(values, p: float) -> float:
    """The `p`-th percentile (0-100) of `values`, NaN when there are none."""
    a = np.asarray(values, dtype=np.float64)
    return float(np.percentile(a, p)) if a.size else math.nan


def wilson95(k: int, n: int) -> tuple[float, float]:
    """The Wilson score interval (95 %) of `k` successes in `n` trials; NaNs when n = 0."""
    if n == 0:
        return (math.nan, math.nan)
    p, z2 = k / n, Z95 * Z95
    denom = 1 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = Z95 / denom * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return (max(0.0, centre - half), min(1.0, centre + half))


def rate_record(rows: list[dict], key: str) -> dict:
    """How many of `rows` have `key` true, as {count, rate, ci95} (the studies' summaries)."""
    k = sum(bool(r[key]) for r in rows)
    return {"count": k, "rate": k / len(rows), "ci95": list(wilson95(k, len(rows)))}


def rate_text(r: dict) -> str:
    """A {count, rate, ci95} rate in % with its Wilson 95 % interval: "50 [31–69]"."""
    lo, hi = r["ci95"]
    return f"{100 * r['rate']:.0f} [{100 * lo:.0f}–{100 * hi:.0f}]"
