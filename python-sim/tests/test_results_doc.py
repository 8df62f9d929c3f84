"""`ikq_sim.results`: the README's and docs/results.md's results are generated from the committed
runs, a stale or hand-edited figure is found, and the sections' rules (rates with intervals, the
tuning's choice, a missing cell) hold on runs made up for the test."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from ikq_sim.results import document, paper_loop, table1
from ikq_sim.results.runs import SCENARIOS, Runs, cell, rate

REPO = Path(__file__).resolve().parents[2]


def test_the_committed_texts_are_what_the_runs_give():
    assert document.regenerate(REPO, check=True, log=lambda m: None) == 0


def checkout_copy(tmp_path: Path) -> Path:
    """The two generated files and the runs they read, in a scratch checkout."""
    (tmp_path / "docs").mkdir()
    for name in ("README.md", "docs/results.md"):
        shutil.copy(REPO / name, tmp_path / name)
    (tmp_path / "results").symlink_to(REPO / "results")
    return tmp_path


def test_a_hand_edited_figure_is_found_and_rewritten(tmp_path):
    repo = checkout_copy(tmp_path)
    readme = repo / "README.md"
    text = readme.read_text()
    edited = text.replace("| 0 [0–4] |", "| 1 [0–5] |", 1)
    assert edited != text
    readme.write_text(edited)
    said = []
    assert document.regenerate(repo, check=True, log=said.append) == 1
    assert "README.md" in said[-1]
    assert readme.read_text() == edited  # --check writes nothing
    assert document.regenerate(repo, check=False, log=said.append) == 0
    assert readme.read_text() == text


def test_a_file_without_its_markers_is_refused(tmp_path):
    repo = checkout_copy(tmp_path)
    (repo / "docs/results.md").write_text("# Results\n\nno markers here\n")
    said = []
    assert document.regenerate(repo, check=True, log=said.append) == 2
    assert "docs/results.md lacks the markers" in said[-1]


def fake_cell(scenario, mode, n, successes, episodes=30, collisions=0) -> dict:
    return {
        "scenario": scenario,
        "mode": mode,
        "n_points": n,
        "episodes": episodes,
        "successes": successes,
        "collisions": collisions,
        "success_rate": successes / episodes,
        "success_rate_ci95": [0.1, 0.9],
        "collision_rate": collisions / episodes,
        "success_any_step_rate": successes / episodes,
        "min_distance_m": 0.02,
    }


def test_rates_carry_their_interval_and_a_missing_one_says_so():
    c = fake_cell("middle", "ikinqp-rl", 2, 15)
    assert rate(c, "success_rate") == "50 [10–90]"
    assert rate(c, "collision_rate") == "0 [—]"  # a run made before intervals were computed
    assert rate(c, "goal_termination_rate") == "—"


def test_the_tuning_keeps_the_papers_clip_unless_another_beats_it_by_more_than_the_margin():
    def run(clip, successes_by_n):
        cells = [
            fake_cell(sc, "ikinqp-rl", n, k) for n, k in successes_by_n.items() for sc in SCENARIOS
        ]
        return {"cells": cells, "corrector_params": {"action_clip_rad": clip}}

    paper_clip = run(0.2, {1: 20, 2: 21, 7: 9})
    close = run(0.3, {2: 22})  # 3 more successes over the three cells: within the margin
    rows = [(0.2, n, paper_clip) for n in (1, 2, 7)] + [(0.3, 2, close)]
    n, clip, by_n, by_clip = paper_loop.tuning_choice(rows)
    assert (n, clip) == (2, 0.2)
    assert by_n == {1: 60, 2: 63, 7: 27} and by_clip == {0.2: 63, 0.3: 66}
    far = run(0.3, {2: 23})  # 6 more: beyond it
    assert paper_loop.tuning_choice([*rows[:3], (0.3, 2, far)])[1] == 0.3


def test_a_condition_a_run_lacks_is_a_dash_not_an_error():
    s = {
        "cells": [
            fake_cell("middle", "baseline", None, 20),
            fake_cell("middle", "ikinqp-rl", 2, 30),
        ]
    }
    lines = table1.table1(s)
    assert cell(s, "far-away", "baseline") is None
    far = next(line for line in lines if line.startswith("| far-away"))
    assert far.count("—") >= 6  # no baseline, no corrected cell
    middle = next(line for line in lines if line.startswith("| middle"))
    assert "100 [10–90]" in middle and "0.0200" in middle


def test_runs_read_the_summaries_of_one_checkout(tmp_path):
    (tmp_path / "results" / "a").mkdir(parents=True)
    (tmp_path / "results" / "a" / "summary.json").write_text(json.dumps({"cells": []}))
    runs = Runs(tmp_path)
    assert runs.has("a") and not runs.has("b")
    assert runs.load("a") == {"cells": [], "_dir": "results/a"}
    assert runs.sweep("b") is None
