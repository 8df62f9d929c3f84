"""The statistics module against published values and numpy, as its Rust twin is tested."""

from __future__ import annotations

import math

import pytest

from ikq_sim.stats import percentile, wilson95


@pytest.mark.parametrize(
    ("k", "n", "want"),
    # Newcombe (1998), Statistics in Medicine 17:857, Table II, method 3 (Wilson score).
    [(81, 263, (0.2553, 0.3662)), (15, 148, (0.0624, 0.1605)), (0, 20, (0.0, 0.1611))],
)
def test_wilson_intervals_match_published_values(k, n, want):
    assert wilson95(k, n) == pytest.approx(want, abs=5e-5)


def test_edges_and_percentiles():
    assert wilson95(100, 100)[1] == 1.0 and 0.96 < wilson95(100, 100)[0] < 0.97
    assert all(math.isnan(x) for x in wilson95(0, 0))
    assert percentile([1, 2, 3, 4], 50) == 2.5 and percentile([1, 2, 3, 4], 99) == pytest.approx(
        3.97
    )
    assert math.isnan(percentile([], 50))


def test_a_studys_rate_is_counted_and_written_with_its_interval():
    from ikq_sim.stats import rate_record, rate_text, wilson95

    rows = [{"hit": True}, {"hit": False}, {"hit": 1}, {"hit": 0}]
    r = rate_record(rows, "hit")
    assert (r["count"], r["rate"]) == (2, 0.5) and r["ci95"] == list(wilson95(2, 4))
    lo, hi = wilson95(2, 4)
    assert rate_text(r) == f"50 [{100 * lo:.0f}–{100 * hi:.0f}]"
