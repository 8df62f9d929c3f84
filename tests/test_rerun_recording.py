"""`ikq-orchestrator run --rerun-save`: the whole run recorded headless by the rerun bridge,
read back with rerun's own reader (tests/tools/rrd_contents.py, in .venv-viz)."""

from __future__ import annotations

import csv
import json
import subprocess

from conftest import FIXTURES, REPO, orchestrator_run, write_experiment

VIZ_PYTHON = REPO / ".venv-viz" / "bin" / "python"


def record(tmp_path, run: str, **experiment) -> tuple[list[dict], dict]:
    """Run an experiment of one episode per cell with --rerun-save; its episodes.csv rows and
    what the recording holds (rerun's own reader)."""
    exp = write_experiment(tmp_path / "exp.toml", name=run, episodes=1, **experiment)
    out, rrd = tmp_path / "out", tmp_path / "run.rrd"
    proc = orchestrator_run(exp, out, "--run", run, "--rerun-save", str(rrd), workers=1)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with (out / "episodes.csv").open() as f:
        episodes = list(csv.DictReader(f))
    read = subprocess.run(
        [str(VIZ_PYTHON), str(REPO / "tests" / "tools" / "rrd_contents.py"), str(rrd)],
        capture_output=True,
        text=True,
        check=True,
    )
    return episodes, json.loads(read.stdout)


def test_a_recorded_run_holds_every_step_the_scene_and_each_outcome(tmp_path):
    episodes, got = record(
        tmp_path,
        "rrd-e2e",
        seed=3,
        modes=["baseline", "ikinqp-rl"],
        scenarios=[str(FIXTURES / "appear-mid-episode.toml")],
        n_points=7,
    )
    assert len(episodes) == 2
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
    found, got = record(
        tmp_path,
        "rrd-moving",
        seed=10000,  # a tuning seed
        modes=["ikinqp-rl", "shield"],
        scenarios=[str(FIXTURES / "forearm-sweep.toml")],
        n_points=2,
    )
    episodes, rows = {ep["mode"]: ep for ep in found}, got["rows"]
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
