"""The compose deployment on this machine's Docker engine (deploy/compose.yaml, images from
deploy/images/build.sh, nothing pulled): the stack with 2 workers runs a 2-episode-per-cell
experiment to completion; then with 3 workers, one killed (`docker kill`) and one cut off the
network (`docker network disconnect`) mid-run, the experiment still completes with every
episode counted exactly once; `docker-compose down` leaves nothing running. Each service's
container holds only its own identity's secrets (and the health probe's), 0600 files in 0700
directories, and the CA's key is in none.

Set IKQ_SKIP_DOCKER=1 to skip on a machine without Docker (CI has it)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO

pytestmark = pytest.mark.skipif(
    os.environ.get("IKQ_SKIP_DOCKER") == "1", reason="IKQ_SKIP_DOCKER=1"
)

PROJECT = "ikqtest"
TAG = "e2e-test"
COMPOSE = ["docker-compose", "-f", str(REPO / "deploy" / "compose.yaml"), "-p", PROJECT]


def sh(cmd, env=None, timeout=600, check=True) -> subprocess.CompletedProcess:
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    if check and out.returncode != 0:
        pytest.fail(f"{' '.join(cmd)} failed ({out.returncode}):\n{out.stderr[-3000:]}")
    return out


def container(service: str, index: int = 1) -> str:
    return f"{PROJECT}_{service}_{index}"


def images_and_secrets(secrets: Path, results: Path) -> dict:
    """The images (debug binaries: the same code without a second cold build; a tag of its
    own, so the user's `latest` images stay what they were), the secrets in `secrets`, and the
    stack's settings for the small experiment with results in `results`."""
    build_env = dict(
        os.environ,
        IKQ_IMAGE_PROFILE=os.environ.get("IKQ_IMAGE_PROFILE", "debug"),
        IKQ_TAG=TAG,
    )
    sh(["bash", str(REPO / "deploy" / "images" / "build.sh")], env=build_env, timeout=3600)
    sh(
        [
            sys.executable,
            str(REPO / "deploy" / "zenoh" / "make_secrets.py"),
            str(secrets),
            "--path",
            "/etc/ikq/zenoh/secrets",
        ]
    )
    return dict(
        os.environ,
        IKQ_SECRETS=str(secrets),
        IKQ_RESULTS=str(results),
        IKQ_EXPERIMENTS=str(REPO / "tests" / "fixtures" / "compose"),
        IKQ_EXPERIMENT="small.toml",
        IKQ_EPISODES="2",
        IKQ_TAG=TAG,
    )


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    results = tmp_path_factory.mktemp("results")
    env = images_and_secrets(tmp_path_factory.mktemp("secrets"), results)
    env["IKQ_ROUTER_PORT"] = "0"
    yield env, results
    sh([*COMPOSE, "down", "-v", "--timeout", "5"], env=env, check=False)


def run(env, name: str, workers: int, during=None) -> dict:
    """One experiment through the stack; `during()` runs once it is under way."""
    env = dict(env, IKQ_RUN=name)
    sh([*COMPOSE, "up", "-d", "--scale", f"worker={workers}"], env=env, timeout=900)
    if during is not None:
        during()
    waited = sh(["docker", "wait", container("orchestrator")], timeout=900)
    code = int(waited.stdout.strip())
    logs = sh(["docker", "logs", container("orchestrator")], check=False)
    assert code == 0, logs.stderr[-3000:]
    return json.loads((Path(env["IKQ_RESULTS"]) / name / "summary.json").read_text())


def finished_jobs(name: str) -> int:
    logs = sh(["docker", "logs", name], check=False)
    return (logs.stdout + logs.stderr).count("collided=")


def wait_until(pred, what: str, timeout_s: float = 300) -> None:
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > timeout_s:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.5)


def check_counts(summary: dict) -> None:
    cells = summary["cells"]
    assert len(cells) == 4  # 2 scenarios x (baseline, ikinqp-rl n=3)
    assert all(c["episodes"] == 2 for c in cells)
    assert summary["run"]["counted"] == summary["run"]["jobs"] == 8
    for c in cells:
        if c["mode"] == "ikinqp-rl":
            assert c["collisions"] == 0 and c["uncorrected_steps"] == 0


# What each service's container may see under /etc/ikq: its own identity's directory, and the
# health probe's where compose runs a health check (ikq-alive).
MOUNTS = {
    "router": ["router"],
    "registry": ["registry", "probe"],
    "corrector": ["corrector", "probe"],
    "worker": ["worker", "probe"],
    "rerun": ["rerun", "probe"],
    "orchestrator": ["orchestrator"],
}


def test_each_container_holds_only_its_own_secrets(stack):
    # SEC-24
    env, _ = stack
    secrets = Path(env["IKQ_SECRETS"])
    for service, identities in MOUNTS.items():
        # the service's own container (its volumes, its image), without its dependencies
        listing = sh(
            [
                *COMPOSE,
                "run",
                "--rm",
                "--no-deps",
                "-T",
                service,
                "bash",
                "-c",
                "find /etc/ikq/zenoh/secrets -mindepth 1 -printf '%m %P\\n';"
                " find / -xdev -name ca-key.pem",
            ],
            env=env,
            timeout=120,
        ).stdout.split("\n")
        want = []
        for ident in identities:
            want.append(f"700 {ident}")
            want += [f"600 {ident}/{f.name}" for f in (secrets / ident).iterdir()]
        # nothing else: no other identity's directory (a worker sees neither the registry's nor
        # the guest's), no users.txt outside the router's, no ca-key.pem anywhere
        assert sorted(x for x in listing if x) == sorted(want), service


def test_compose_runs_scales_and_survives_a_killed_and_a_cut_off_worker(stack):
    env, results = stack
    first = run(env, "c1", workers=2)
    check_counts(first)
    assert first["run"]["workers"] == 2
    assert (results / "c1" / "episodes.csv").read_text().count("\n") == 9

    before = {i: finished_jobs(container("worker", i)) for i in (1, 2)}

    def break_two_workers():
        # both are busy with the new run's episodes when they go
        wait_until(
            lambda: all(finished_jobs(container("worker", i)) > before[i] for i in (1, 2)),
            "workers 1 and 2 to finish an episode of the second run",
        )
        sh(["docker", "kill", container("worker", 1)])
        sh(["docker", "network", "disconnect", f"{PROJECT}_default", container("worker", 2)])

    second = run(env, "c2", workers=3, during=break_two_workers)
    check_counts(second)
    with (results / "c2" / "episodes.csv").open() as f:
        rows = f.read().splitlines()[1:]
    job_ids = [r.split(",")[0] for r in rows]
    assert len(job_ids) == 8 and len(set(job_ids)) == 8
    assert second["run"]["expired_leases"] >= 1, second["run"]

    sh([*COMPOSE, "down", "-v", "--timeout", "5"], env=env)
    left = sh(["docker", "ps", "-aq", "--filter", f"label=com.docker.compose.project={PROJECT}"])
    assert left.stdout.strip() == ""
    # the rerun bridge recorded both runs into the results directory: every step of every
    # episode (more in the second run, where the lost workers' episodes ran twice)
    for name, exact in (("c1", True), ("c2", False)):
        got = json.loads(
            sh(
                [
                    str(REPO / ".venv-viz" / "bin" / "python"),
                    str(REPO / "tests" / "tools" / "rrd_contents.py"),
                    str(results / name / "run.rrd"),
                ]
            ).stdout
        )
        assert got["recordings"] == [name]
        with (results / name / "episodes.csv").open() as f:
            header, *lines = f.read().splitlines()
        cols = header.split(",")
        for line in lines:
            row = dict(zip(cols, line.split(","), strict=False))
            rows = got["rows"].get(f"/episodes/{row['job_id']}/distance/measured_m", 0)
            steps = int(row["steps"])
            assert rows == steps if exact else rows >= steps, (name, row["job_id"], rows, steps)


def test_compose_survives_the_router_the_corrector_and_the_registry_going_away(stack):
    """Faults of a real deployment, one after the other in one run (each once an episode of the
    run was counted since the last): the router killed and started again; the corrector cut off
    the network for 10 s (the arm holds on a missing reply); the registry killed and started
    again (its state file in its volume). The run finishes with every episode counted once, no
    corrected episode colliding or taking an uncorrected step; the time from each fault to the
    next counted episode is printed."""
    env, results = stack
    env = dict(env, IKQ_EPISODES="6")
    recovered = {}

    def counted() -> int:
        return sum(finished_jobs(container("worker", i)) for i in (1, 2))

    def after(fault: str, act) -> None:
        at = counted()
        wait_until(lambda: counted() > at, f"an episode before the {fault}")
        t0, at = time.monotonic(), counted()
        act()
        wait_until(lambda: counted() > at, f"an episode after the {fault}", timeout_s=240)
        recovered[fault] = time.monotonic() - t0

    def faults():
        after("router restart", lambda: sh(["docker", "restart", "-t", "0", container("router")]))
        network = f"{PROJECT}_default"

        def cut_corrector():
            sh(["docker", "network", "disconnect", network, container("corrector")])
            time.sleep(10)
            sh(["docker", "network", "connect", network, container("corrector")])

        after("corrector partition (10 s)", cut_corrector)
        after(
            "registry restart", lambda: sh(["docker", "restart", "-t", "0", container("registry")])
        )

    summary = run(env, "c3", workers=2, during=faults)
    cells = summary["cells"]
    assert summary["run"]["counted"] == summary["run"]["jobs"] == 24
    with (results / "c3" / "episodes.csv").open() as f:
        job_ids = [r.split(",")[0] for r in f.read().splitlines()[1:]]
    assert len(job_ids) == 24 and len(set(job_ids)) == 24
    for c in cells:
        if c["mode"] == "ikinqp-rl":
            assert c["collisions"] == 0 and c["uncorrected_steps"] == 0, c
    print("REL faults, seconds from the fault to the next counted episode:", recovered)
    sh([*COMPOSE, "down", "-v", "--timeout", "5"], env=env)
