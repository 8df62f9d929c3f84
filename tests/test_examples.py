"""The examples run as a user would run them (examples/), one short episode each."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO
from ikq_sim import summary as run_summary

EXAMPLES = REPO / "examples"


FOREARM_SCENARIO = """
name = "forearm"
[target]
center_m = [-0.225, 0.20, 0.825]
half_extents_m = [0.03, 0.03, 0.025]
[[obstacles]]
id = "forearm"
kind = "capsule"
a_m = [-0.36, 0.06, 0.92]
b_m = [-0.09, 0.07, 0.95]
radius_m = 0.045
"""


@pytest.mark.parametrize("scenario", ["middle", "panda-middle", "forearm.toml"])
def test_own_policy_runs_a_module_policy_through_the_whole_system(tmp_path, scenario):
    """On each arm: the corrector service serves both models, each request naming its robot;
    and with a capsule obstacle (a forearm), which the registry holds and the corrector plans
    against."""
    if scenario.endswith(".toml"):
        path = tmp_path / scenario
        path.write_text(FOREARM_SCENARIO)
        scenario = str(path)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / "own_policy.py"), "--episodes", "1", "--out", str(out)]
        + ["--scenario", scenario],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = run_summary.load(out)
    cells = {c["mode"]: c for c in summary["cells"]}
    assert set(cells) == {"baseline", "ikinqp-rl"}
    corrected = cells["ikinqp-rl"]
    assert corrected["collisions"] == 0 and corrected["uncorrected_steps"] == 0, corrected
    assert corrected["min_distance_m"] >= 0.015
    assert corrected["held"] < corrected["corrector_calls"], "the corrector must answer"
    workers = [w["versions"] for w in summary["provenance"]["workers"].values()]  # 2 by default
    assert workers and all(w["policy"] == "random_policy:make" for w in workers)
    assert all(len(w["policy_source_sha256"]) == 64 for w in workers)


@pytest.mark.parametrize(
    ("policy", "allow", "says"),
    [
        # a module that is allowed but does not import
        ("no_such_module_here:make", "no_such_module_here", "cannot import"),
        # any importable callable (the adversary's `os:mkdir`) runs nothing: the workers
        # import only the shipped factories unless their operator allows more
        ("os:mkdir", None, "module 'os' is not on this worker's allow-list"),
    ],
)
def test_a_policy_that_cannot_run_stops_the_run_before_anything_starts(
    tmp_path, policy, allow, says
):
    out = tmp_path / "out"
    env = {k: v for k, v in os.environ.items() if k != "IKQ_ALLOW_POLICY"}
    proc = subprocess.run(
        [sys.executable, "-m", "ikq_sim.rollout", "--scenario", "middle", "--episodes", "1"]
        + ["--policy", policy, "--out", str(out)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
        env=env if allow is None else {**env, "IKQ_ALLOW_POLICY": allow},
    )
    assert proc.returncode != 0
    assert f"policy {policy}: " in proc.stderr and says in proc.stderr, proc.stderr
    assert not out.exists()


@pytest.mark.parametrize(
    ("script", "expected"),
    [
        (["own_scenario.py", "--seed", "1", "--quiet"], "my-shelf seed 1: collided=False"),
        (["panda.py", "--seed", "0"], "panda-middle (panda) seed 0 corrected: collided=False"),
        (["lift.py", "--robot", "UR5e", "--seed", "1"], "lift (UR5e) seed 1 corrected: touched=[]"),
    ],
)
def test_in_process_examples_run_without_a_contact(script, expected):
    """Your own scenario (the Kinova), the Panda, and robosuite's stock Lift (the UR5e), each
    through ikq_sim.SafetyWrapper."""
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / script[0]), *script[1:]],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert expected in proc.stdout, proc.stdout


def test_an_arm_from_its_own_urdf_in_the_two_documented_commands(tmp_path):
    """docs/corrector.md's two commands on robosuite's Panda URDF as it ships: export, then
    corrected motion round a box that MuJoCo measures on the URDF's own meshes."""
    import robosuite

    urdf = (
        Path(robosuite.__file__).parent
        / "models/assets/bullet_data/panda_description/urdf/panda_arm.urdf"
    )
    chain = ["--base", "panda_link0", "--tip", "panda_link8"]
    model = tmp_path / "my_panda"
    export = [sys.executable, "-m", "ikq_sim.export.cli", "--urdf", str(urdf), *chain]
    export += ["--home", "0,0.196,0,-2.618,0,2.94,0.785", "--out", str(model)]
    proc = subprocess.run(export, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "into" in proc.stdout and "self pairs checked" in proc.stdout
    run = [sys.executable, str(EXAMPLES / "own_arm.py"), "--model", str(model), "--urdf", str(urdf)]
    run += [*chain, "--episodes", "2", "--steps", "200"]
    proc = subprocess.run(run, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr[-3000:]
    assert "2 of 2 goals reached" in proc.stdout and "0 episodes touching" in proc.stdout
