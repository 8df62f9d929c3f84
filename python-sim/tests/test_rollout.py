"""A short standalone rollout of the shipped policy writes a valid summary and episode table."""

from __future__ import annotations

import csv
import json

from ikq_sim import summary as run_summary
from ikq_sim.rollout import main


def test_two_episode_rollout_is_an_experiment_run(tmp_path, corrector_bin, capfd):
    """ikq-rollout writes the experiment its flags describe and runs it through
    ikq-orchestrator: one summary shape (cells), the resolved parameters recorded."""
    out = tmp_path / "run"
    args = ["--scenario", "middle", "--modes", "baseline", "--mode", "ikinqp-rl"]
    args += ["--episodes", "2", "--seed", "3", "--n-points", "3", "--param", "buffer_m=0.02"]
    args += ["--out", str(out), "--no-progress"]
    args += ["--orchestrator-bin", str(corrector_bin.parent / "ikq-orchestrator")]
    assert main(args) == 0
    printed = capfd.readouterr()
    assert printed.out.count("| middle |") == 1, printed.out  # the table once, not twice
    assert "experiment.toml" in printed.err and "rates.png" in printed.err
    summary = run_summary.load(out)  # checked against the schema
    cells = {c["mode"]: c for c in summary["cells"]}
    assert set(cells) == {"baseline", "ikinqp-rl"}
    assert cells["ikinqp-rl"]["n_points"] == 3 and cells["baseline"]["n_points"] is None
    for c in cells.values():
        assert c["scenario"] == "middle" and c["episodes"] == 2
        assert c["collision_rate"] == c["collisions"] / 2
    assert cells["ikinqp-rl"]["uncorrected_steps"] == 0
    assert "buffer_m = 0.02" in (out / "experiment.toml").read_text()
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert sorted(int(r["seed"]) for r in rows) == [3, 3, 4, 4]
    assert (out / "table.md").read_text().startswith("|")
    assert (out / "rates.png").is_file() and (out / "closest_distance.png").is_file()


def test_report_reads_run_directories(tmp_path, capsys):
    from ikq_sim.report import main as report

    run = tmp_path / "run" / "middle"
    run.mkdir(parents=True)
    cell = {
        "scenario": "middle",
        "mode": "baseline",
        "n_points": None,
        "episodes": 10,
        "collision_rate": 0.9,
        "success_rate": 1.0,
        "min_distance_m": -0.01,
    }
    train = {**cell, "scenario": "train", "collision_rate": 0.0}
    summary = {"cells": [cell, train]}
    (run / "summary.json").write_text(json.dumps(summary))
    assert report([str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out.splitlines()
    (row,) = [line for line in out if line.startswith("| middle")]
    # ours 90, the paper's Table I 100; success ours 100, the paper's text 100
    assert "| 90 | 100 | 100 | 100 |" in row, row
    (row,) = [line for line in out if line.startswith("| train")]
    assert "| 0 | — | 100 | — |" in row, row
    assert report([str(tmp_path / "empty")]) == 2


def test_bad_scenario_is_a_clean_error(tmp_path, capsys):
    assert main(["--scenario", "nowhere", "--episodes", "1", "--out", str(tmp_path / "r")]) == 2
    assert "not a shipped name" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_corrected_rollout_executes_only_corrected_points(tmp_path):
    """ikinqp-rl (Algorithm 1 through the in-process corrector): every simulator step is either a
    corrected point or a braking hold, never the policy's own action."""
    from ikq_sim.corrected import LocalCorrector, run_corrected
    from ikq_sim.env.gym_env import ReachGymEnv
    from ikq_sim.env.scenario import load
    from ikq_sim.episode import MeasuredEnv
    from ikq_sim.policy.numpy_policy import NumpyPolicy

    env = MeasuredEnv(ReachGymEnv(load("middle")))
    client = LocalCorrector()
    policy = NumpyPolicy.load()
    try:
        obs, _ = env.reset(0)
        stats = run_corrected(env, policy, client, 7, obs)
    finally:
        client.close()
    assert stats.calls > 0
    assert stats.executed_points > 0
    assert env.steps == stats.executed_points + stats.held
