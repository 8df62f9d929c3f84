"""`ikq-loadgen` against real services: a small version of scripts/capacity.sh."""

from __future__ import annotations

import json
import subprocess

from conftest import BIN_DIR


def test_simulated_workers_get_every_correction_answered_at_a_small_load(system, tmp_path):
    system.registry()
    system.corrector()
    out = tmp_path / "capacity.json"
    proc = subprocess.run(
        [str(BIN_DIR / "ikq-loadgen"), "--workers", "1,3", "--seconds", "1.5"]
        + ["--out", str(out), *system.flags],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    assert doc["replicas"] == 1
    one, three = (s["report"] for s in doc["steps"])
    assert (one["workers"], three["workers"]) == (1, 3)
    for r in (one, three):
        # a debug corrector still answers every one of a few workers' corrections in time
        assert r["corrections_per_s"] > 5 and r["correction_timeouts"] == 0, r
        assert r["correction_refusals"] == 0 and r["scene_updates_per_s"] > 0, r
        assert r["traces_per_s"] > r["corrections_per_s"]  # 2 samples per correction
    assert "| 3 |" in proc.stdout


def test_simulated_workers_lease_and_report_against_the_orchestrator(system, tmp_path):
    from conftest import write_experiment

    exp = write_experiment(
        tmp_path / "exp.toml", name="cap", episodes=5000, modes=["baseline"], scenarios=["train"]
    )
    system.orchestrator(exp, "cap", tmp_path / "run")
    out = tmp_path / "orchestrator.json"
    system.registry()
    system.corrector()
    proc = subprocess.run(
        [str(BIN_DIR / "ikq-loadgen"), "--workers", "1,2", "--seconds", "1"]
        + ["--orchestrator-run", "cap", "--out", str(out), *system.flags],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(out.read_text())["orchestrator_steps"]
    assert [r["workers"] for r in rows] == [1, 2]
    for r in rows:
        assert r["corrections_per_s"] > 20, r  # lease-and-result cycles per second
        assert r["correction_timeouts"] == 0 and r["correction_refusals"] == 0, r
