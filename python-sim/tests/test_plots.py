"""`ikq-plot` turns run directories into paper figures (and a training directory into its
learning curve)."""

from __future__ import annotations

import csv
import json

import pytest

from ikq_sim.plots import main


def test_plots_are_written_for_every_cell(tmp_path):
    cells = [
        {
            "scenario": s,
            "mode": m,
            "n_points": n,
            "collision_rate": c,
            # at 100 % Wilson's upper bound comes back a hair below 1 (as the orchestrator's)
            "collision_rate_ci95": [max(c - 0.1, 0.0), min(c + 0.1, 1.0 - 1e-16)],
            "success_rate": 0.5,
            "success_rate_ci95": [0.4, 0.6],
        }
        for s in ("middle", "far-away")
        for m, n, c in (("baseline", None, 1.0), ("ikinqp-rl", 3, 0.0), ("ikinqp-rl", 7, 0.0))
    ]
    (tmp_path / "summary.json").write_text(json.dumps({"cells": cells}))
    with (tmp_path / "episodes.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, ["scenario", "mode", "n_points", "episode", "min_distance_m"])
        w.writeheader()
        for c in cells:
            for e in range(5):
                w.writerow(
                    {
                        **{k: c[k] for k in ("scenario", "mode")},
                        "n_points": c["n_points"] or "",
                        "episode": e,
                        "min_distance_m": 0.02 + 0.001 * e,
                    }
                )
    assert main([str(tmp_path)]) == 0
    for name in ("closest_distance.png", "rates.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    # Elsewhere, as vectors too, named after the run.
    out = tmp_path / "figures"
    assert main([str(tmp_path), "--out", str(out), "--format", "png,pdf"]) == 0
    for name in ("closest_distance", "rates"):
        assert (out / f"{tmp_path.name}-{name}.pdf").read_bytes()[:5] == b"%PDF-"
        assert (out / f"{tmp_path.name}-{name}.png").is_file()


def test_a_sweep_over_n_gets_its_own_figure(tmp_path):
    cells = [
        {
            "scenario": "middle",
            "mode": "ikinqp-rl",
            "n_points": n,
            "success_rate": 0.1 * n,
            "success_rate_ci95": [0.1 * n - 0.05, 0.1 * n + 0.05],
            "success_any_step_rate": 0.5,
            "success_any_step_rate_ci95": [0.4, 0.6],
            "min_distance_m": 0.02,
        }
        for n in (1, 2, 3, 7)
    ]
    (tmp_path / "summary.json").write_text(json.dumps({"cells": cells}))
    (tmp_path / "episodes.csv").write_text("scenario,mode,n_points,episode,min_distance_m\n")
    assert main([str(tmp_path), "--format", "svg"]) == 0
    assert b"<svg" in (tmp_path / "n_sweep.svg").read_bytes()[:500]
    assert not (tmp_path / "rates.svg").exists()


def test_an_unknown_format_is_refused_naming_the_flag(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main([str(tmp_path), "--format", "png,jpeg"])
    assert "--format: jpeg" in capsys.readouterr().err


def test_a_directory_without_results_is_a_clean_error(tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
    assert "summary.json" in capsys.readouterr().err


def test_a_training_directory_gets_its_learning_curve(tmp_path):
    (tmp_path / "progress.csv").write_text(
        "steps,success_rate_50,goal_termination_rate_50,return_50,wall_s\n"
        "10000,0.08,0.0,-23.7,409.1\n20000,0.4,0.1,-10.2,800.0\n"
    )
    assert main([str(tmp_path)]) == 0
    png = tmp_path / "learning_curve.png"
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_the_paper_s_markers_only_on_the_paper_s_experiment(tmp_path):
    """Issue 36: a user's run of a scenario that happens to be named `middle` with their own
    policy gets no paper markers unless asked (`--paper on`); the paper's experiment gets them."""
    from pathlib import Path

    from ikq_sim.plots import is_paper_run, pyplot, rates

    repo = Path(__file__).resolve().parents[2]
    assert is_paper_run(repo / "results" / "table1-paper")
    summary = json.loads((repo / "results" / "table1-paper" / "summary.json").read_text())
    text = summary["provenance"]["experiment_toml"]
    for edited in (
        'policy = "mine:make"\n' + text,  # top level, before [corrector]
        text.replace('"middle"', '"my/middle.toml"', 1),
    ):
        summary["provenance"]["experiment_toml"] = edited
        (tmp_path / "summary.json").write_text(json.dumps(summary))
        assert not is_paper_run(tmp_path), edited

    plt = pyplot()
    cells = [
        {**c, "collision_rate_ci95": [0, 0.1], "success_rate_ci95": [0, 0.1]}
        for c in summary["cells"]
    ]
    for marks, expected in ((True, True), (False, False)):
        fig = rates(plt, "x", cells, marks)
        labels = {line.get_label() for ax in fig.axes for line in ax.lines}
        assert ("paper (Table I)" in labels) == expected, labels
        plt.close(fig)
