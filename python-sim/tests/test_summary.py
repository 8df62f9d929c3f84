"""`summary.json` is read against its schema (`ikq.v1.RunSummary`, proto/ikq/v1/report.proto).
The end-to-end runs (tests/test_system_runs.py) load what the orchestrator really writes."""

from __future__ import annotations

import json

import pytest

from ikq_sim import summary as run_summary


def written(**cell) -> dict:
    """A summary as serde writes one: a mode by its name, NaN as null (also inside a list)."""
    base = {
        "scenario": "middle",
        "mode": "ikinqp-rl",
        "n_points": 2,
        "episodes": 0,
        "collision_rate": None,
        "collision_rate_ci95": [None, None],
        "median_time_to_goal_s": None,
        "off_plan_stops": 3,
    }
    return {
        "schema_version": 3,
        "experiment": "t",
        "episodes_per_cell": 0,
        "seed": 1,
        "corrector_params": {"buffer_m": 0.015, "qd1_rad_s": [], "detour": "imagined"},
        "corrector_params_by_robot": {"kinova3": {"buffer_m": 0.015}},
        "run": {"run": "r", "jobs": 0, "wall_s": 1.5},
        "provenance": {
            "orchestrator": {"git_revision": "", "git_dirty": None},
            "workers": {"w1": {"versions": {"mujoco": "3.3.0"}}},
        },
        "failed_jobs": [{"job_id": "j", "errors": ["e"]}],
        "cells": [{**base, **cell}],
    }


def test_a_summary_as_the_orchestrator_writes_it_is_the_message(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps(written()))
    summary = run_summary.load(tmp_path)
    assert summary["cells"][0]["off_plan_stops"] == 3  # the dict, as written
    message = run_summary.check(summary)
    cell = message.cells[0]
    assert (cell.mode, cell.n_points, cell.off_plan_stops) == (2, 2, 3)  # MODE_IKINQP_RL
    assert all(x != x for x in cell.collision_rate_ci95)  # NaN
    assert message.provenance.workers["w1"].versions["mujoco"] == "3.3.0"


@pytest.mark.parametrize(
    ("cell", "named"),
    [
        ({"success_rate_p95": 0.5}, "success_rate_p95"),  # a field the schema has not
        ({"episodes": "ten"}, "episodes"),
        ({"mode": "fast"}, "fast"),
    ],
)
def test_what_the_schema_does_not_allow_is_refused_naming_it(tmp_path, cell, named):
    (tmp_path / "summary.json").write_text(json.dumps(written(**cell)))
    with pytest.raises(ValueError, match=named) as e:
        run_summary.load(tmp_path)
    assert str(tmp_path) in str(e.value)


def test_a_worker_software_map_must_sit_under_versions():
    summary = written()
    summary["provenance"]["workers"] = {"w1": {"mujoco": "3.3.0"}}  # layout 2's shape
    with pytest.raises(ValueError, match="mujoco"):
        run_summary.check(summary)


def test_summaries_of_earlier_layouts_are_read_as_they_are(tmp_path):
    old = written(timeouts=4)  # a field cells had before layout 3
    old["schema_version"] = 2
    (tmp_path / "summary.json").write_text(json.dumps(old))
    assert run_summary.load(tmp_path / "summary.json")["cells"][0]["timeouts"] == 4
