"""`ikq-orchestrator run --rerun-save`: the whole run recorded headless by the rerun bridge,
read back with rerun's own reader (tests/tools/rrd_contents.py, in .venv-viz)."""

from __future__ import annotations

import csv
import json
import subprocess

from conftest import FIXTURES, REPO, orchestrator_run, write_experiment

VIZ_PYTHON = REPO / ".venv-viz" / "bin" / "python"


def test_a_recorded_run_holds_every_step_the_scene_and_each_outcome(tmp_path):
    exp = write_experiment(
        tmp_path / "exp.toml",
        name="rrd",
        episodes=1,
        seed=3,
        modes=["baseline", "ikinqp-rl"],
        scenarios=[str(FIXTURES / "appear-mid-episode.toml")],
        n_points=7,
    )
    out, rrd = tmp_path / "out", tmp_path / "run.rrd"
    proc = orchestrator_run(exp, out, "--run", "rrd-e2e", "--rerun-save", str(rrd), workers=1)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with (out / "episodes.csv").open() as f:
        episodes = list(csv.DictReader(f))
    assert len(episodes) == 2

    read = subprocess.run(
        [str(VIZ_PYTHON), str(REPO / "tests" / "tools" / "rrd_contents.py"), str(rrd)],
        capture_output=True,
        text=True,
        check=True,
    )
    got = json.loads(read.stdout)
    assert got["recordings"] == ["rrd-e2e"]
    rows, texts = got["rows"], got["texts"]
    for ep in episodes:
        e = f"/episodes/{ep['job_id']}"
        steps = int(ep["steps"])
        assert steps > 30
        for series in ("distance/measured_m", "distance/buffer_m", "status/code"):
            assert rows[f"{e}/{series}"] == steps, (e, series)
        assert rows[f"{e}/world/arm"] == steps
        assert rows[f"{e}/world/robot/forearm"] == steps
        assert rows[f"{e}/world/robot/forearm#static"] == 1
        assert rows[f"{e}/world/executed"] == steps
        assert got["timelines"][f"{e}/world/arm"] == ["log_time", "sim_time", "step"]
        assert rows[f"{e}/world/fixed#static"] == 1 and rows[f"{e}/world/target#static"] == 1
        assert rows[f"{e}/world/obstacles"] == 1  # once: it appears at step 30
        corrected = ep["mode"] == "ikinqp-rl"
        assert (rows.get(f"{e}/distance/certificate_m", 0) > 0) == corrected
        (outcome,) = texts[f"{e}/outcome"]
        collided = ep["collided"] == "true"
        success = ep["success"] == "true"
        assert f"collided: {'yes' if collided else 'no'}" in outcome, outcome
        assert f"success: {'yes' if success else 'no'}" in outcome, outcome


def test_moving_obstacles_are_recorded_where_each_step_saw_them_with_the_volume_planned_against(
    tmp_path,
):
    exp = write_experiment(
        tmp_path / "exp.toml",
        name="rrd-moving",
        episodes=1,
        seed=10000,  # a tuning seed
        modes=["ikinqp-rl", "shield"],
        scenarios=[str(FIXTURES / "forearm-sweep.toml")],
        n_points=2,
    )
    out, rrd = tmp_path / "out", tmp_path / "run.rrd"
    proc = orchestrator_run(exp, out, "--run", "rrd-moving", "--rerun-save", str(rrd), workers=1)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with (out / "episodes.csv").open() as f:
        episodes = {ep["mode"]: ep for ep in csv.DictReader(f)}
    read = subprocess.run(
        [str(VIZ_PYTHON), str(REPO / "tests" / "tools" / "rrd_contents.py"), str(rrd)],
        capture_output=True,
        text=True,
        check=True,
    )
    rows = json.loads(read.stdout)["rows"]
    for mode, ep in episodes.items():
        e = f"/episodes/{ep['job_id']}"
        # the forearm and hand move from the first step: drawn at every step, not once
        assert rows[f"{e}/world/capsule_obstacles"] == int(ep["steps"]) == 30, mode
    corrected = f"/episodes/{episodes['ikinqp-rl']['job_id']}/world/planned_against/capsules"
    assert rows[corrected] >= int(episodes["ikinqp-rl"]["corrector_calls"]) - int(
        episodes["ikinqp-rl"]["held"]
    )
    shielded = f"/episodes/{episodes['shield']['job_id']}/world/planned_against/capsules"
    assert shielded not in rows  # the shield plans against reachable sets, not this
