"""The paper's numbers, defined once: Table I (with the "original" version's closest distances)
and Appendix B's n tables on Middle. `scripts/results.py` prints them beside ours and
`ikq-plot` draws them as markers."""

from __future__ import annotations

# Per condition: baseline collision %, corrected collision %, corrected task success %,
# corrected closest distance (m).
TABLE1 = {
    "middle": {"baseline": 100, "collision": 0, "success": 83, "closest_m": 0.0167},
    "partial-block": {"baseline": 86, "collision": 0, "success": 100, "closest_m": 0.0173},
    "far-away": {"baseline": 32, "collision": 0, "success": 100, "closest_m": 0.0184},
}
# The policy alone's task success in each of those conditions, given in the text, not the table
# (Sec. "Results": "All environments in the Baseline condition maintained a 100% per-task
# success rate").
BASELINE_SUCCESS = 100
# Seconds per iKinQP call in the paper.
CALL_S = 0.10
# Appendix B on Middle, 20 episodes per n: (collision %, success % or None where not given).
N_SWEEP_20 = {
    4: (0, 0),
    5: (0, 70),
    6: (0, 95),
    7: (0, 90),
    8: (0, 95),
    9: (20, None),
    11: (15, None),
}
# ... and 100 episodes per n: (collision %, success %, closest distance m).
N_SWEEP_100 = {6: (0, 84, 0.0183), 7: (0, 88, 0.0167), 8: (0, 93, 0.0152)}
# Their "Total Eps Time (s)" (the 20-episode table gives none at n = 4, all timeouts, or 9, 11).
N_SWEEP_20_TIME_S = {5: 46.655, 6: 29.41, 7: 21.71, 8: 16.16}
N_SWEEP_100_TIME_S = {6: 30.65, 7: 24.88, 8: 21.88}
