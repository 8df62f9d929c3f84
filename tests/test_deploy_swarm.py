"""The same images and services on Docker Swarm: `deploy/stack.py` turns deploy/compose.yaml into a
stack file, `docker stack deploy` runs it on a single-node swarm (made for the test when the
engine is not in one), an 8-episode-per-cell experiment completes with every episode counted
exactly once while swarm's tasks of the router, the corrector, the registry and a worker are
killed one after the other (swarm starts new ones: REL-6), then the corrector's task is cut off
the stack's network for 10 s and a worker's for good (`docker network disconnect`: the arm holds
on a missing reply, the lost worker's lease expires and its job is leased again, REL-7), and
`docker stack rm` (and removing the stack's volume) leaves nothing: no service, container,
network or volume of the stack, and an engine that was not a swarm before is not one after.

Set IKQ_SKIP_DOCKER=1 to skip on a machine without Docker (CI has it)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO, free_port
from test_deploy_compose import images_and_secrets, sh, wait_until

pytestmark = pytest.mark.skipif(
    os.environ.get("IKQ_SKIP_DOCKER") == "1", reason="IKQ_SKIP_DOCKER=1"
)

STACK = "ikqswarm"
EPISODES = 8  # per cell, 4 cells: room for the six faults' episodes before and after each
LABEL = f"label=com.docker.stack.namespace={STACK}"


def swarm_state() -> str:
    return sh(["docker", "info", "--format", "{{.Swarm.LocalNodeState}}"]).stdout.strip()


def leftovers() -> dict[str, str]:
    """What of the stack is still there, by kind (empty strings: nothing)."""
    return {
        "services": sh(["docker", "service", "ls", "-q", "--filter", LABEL]).stdout.strip(),
        "containers": sh(["docker", "ps", "-aq", "--filter", LABEL]).stdout.strip(),
        "networks": sh(["docker", "network", "ls", "-q", "--filter", LABEL]).stdout.strip(),
    }


def task_container(service: str) -> str:
    """The running container of one of the stack's services (a worker: the first listed)."""
    label = f"label=com.docker.swarm.service.name={STACK}_{service}"
    ids = sh(["docker", "ps", "-q", "--filter", label, "--filter", "status=running"]).stdout.split()
    assert ids, f"no running task of {service}"
    return ids[0]


def counted() -> int:
    """Episodes the workers reported done so far (every task's log, killed ones included)."""
    logs = sh(["docker", "service", "logs", "--raw", f"{STACK}_worker"], check=False)
    return (logs.stdout + logs.stderr).count("collided=")


def kill_tasks_one_after_another(recovered: dict) -> None:
    """Each of the router's, the corrector's, the registry's and a worker's tasks killed once an
    episode was counted since the last fault; the time from each to the next counted episode
    goes into `recovered`."""
    for service in ("router", "corrector", "registry", "worker"):
        at = counted()
        wait_until(lambda at=at: counted() > at, f"an episode before killing the {service}", 600)
        t0, at = time.monotonic(), counted()
        sh(["docker", "kill", task_container(service)])
        wait_until(lambda at=at: counted() > at, f"an episode after killing the {service}", 300)
        recovered[service] = round(time.monotonic() - t0, 1)


def partition_the_corrector_then_a_worker(recovered: dict) -> None:
    """The corrector's task cut off the stack's overlay network for 10 s, then a worker's for
    good, each once an episode was counted since the last fault; the time from each to the next
    counted episode goes into `recovered`."""
    network = f"{STACK}_default"
    corrector, worker = task_container("corrector"), task_container("worker")

    def cut_corrector() -> None:
        sh(["docker", "network", "disconnect", network, corrector])
        time.sleep(10)
        sh(["docker", "network", "connect", network, corrector])

    for fault, act in (
        ("corrector partition (10 s)", cut_corrector),
        ("worker cut off", lambda: sh(["docker", "network", "disconnect", network, worker])),
    ):
        at = counted()
        wait_until(lambda at=at: counted() > at, f"an episode before the {fault}", 600)
        t0, at = time.monotonic(), counted()
        act()
        wait_until(lambda at=at: counted() > at, f"an episode after the {fault}", 300)
        recovered[fault] = round(time.monotonic() - t0, 1)


def test_swarm_runs_the_stack_through_its_tasks_being_killed_and_leaves_nothing(tmp_path):
    secrets, results = tmp_path / "secrets", tmp_path / "results"
    results.mkdir()
    env = images_and_secrets(secrets, results)
    env.update(IKQ_RUN="s1", IKQ_ROUTER_PORT=str(free_port()), IKQ_WORKERS="2")
    env["IKQ_EPISODES"] = str(EPISODES)
    stack_file = tmp_path / "stack.yaml"
    stack_file.write_text(sh([sys.executable, str(REPO / "deploy" / "stack.py")], env=env).stdout)
    before = swarm_state()
    made_swarm = before != "active"
    if made_swarm:
        sh(["docker", "swarm", "init", "--advertise-addr", "127.0.0.1"])
    try:
        t0 = time.monotonic()
        sh(
            ["docker", "stack", "deploy", "--resolve-image", "never", "-c", str(stack_file), STACK],
            env=env,
        )
        recovered: dict = {}
        kill_tasks_one_after_another(recovered)
        partition_the_corrector_then_a_worker(recovered)
        summary_path = results / "s1" / "summary.json"
        wait_until(summary_path.exists, "the swarm run's summary.json", timeout_s=900)
        wall_s = time.monotonic() - t0
        summary = json.loads(summary_path.read_text())
        jobs = 4 * EPISODES
        assert summary["run"]["counted"] == summary["run"]["jobs"] == jobs
        assert summary["run"]["duplicate_results"] == 0
        assert summary["run"]["expired_leases"] >= 1, summary["run"]  # the cut-off worker's
        for c in summary["cells"]:
            assert c["episodes"] == EPISODES, c
            if c["mode"] == "ikinqp-rl":
                assert c["collisions"] == 0 and c["uncorrected_steps"] == 0, c
        with (results / "s1" / "episodes.csv").open() as f:
            job_ids = [r.split(",")[0] for r in f.read().splitlines()[1:]]
        assert len(job_ids) == jobs and len(set(job_ids)) == jobs
        print("REL-6/7, seconds from each fault to the next counted episode:", recovered)
        # the orchestrator served its one experiment and exited, and swarm left it so
        tasks = ["docker", "service", "ps", f"{STACK}_orchestrator"]
        tasks += ["--format", "{{.CurrentState}}"]
        wait_until(
            lambda: "Complete" in sh(tasks).stdout,
            "the orchestrator's task to complete",
            timeout_s=60,
        )
        print(f"swarm: deploy to summary {wall_s:.1f} s, run wall {summary['run']['wall_s']:.1f} s")
    finally:
        sh(["docker", "stack", "rm", STACK], check=False)
        wait_until(lambda: not any(leftovers().values()), "the stack to be gone", timeout_s=180)
        volume = f"{STACK}_registry-state"
        # the volume frees once its container is gone, a moment after the task
        wait_until(
            lambda: (
                sh(["docker", "volume", "rm", volume], check=False).returncode == 0
                or volume not in sh(["docker", "volume", "ls", "-q"]).stdout.split()
            ),
            "the stack's volume to be removed",
            timeout_s=60,
        )
        left = leftovers()  # while this node is still a manager (`service ls` needs one)
        if made_swarm:
            sh(["docker", "swarm", "leave", "--force"], check=False)
    assert left == {"services": "", "containers": "", "networks": ""}
    volumes = sh(["docker", "volume", "ls", "-q", "--filter", f"name={STACK}_"]).stdout.strip()
    assert volumes == ""
    assert swarm_state() == before


def test_the_stack_file_is_the_compose_file_less_what_swarm_does_not_read(tmp_path):
    """deploy/stack.py: the same services, images, commands and health checks; no depends_on
    or restart; paths absolute; the workers replicated and spread over the nodes."""
    import yaml

    env = dict(os.environ, IKQ_SECRETS="./zenoh/secrets", IKQ_WORKERS="5", IKQ_RUN="r1")
    out = subprocess.run(
        [sys.executable, str(REPO / "deploy" / "stack.py")],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    stack = yaml.safe_load(out.stdout)
    compose = yaml.safe_load((REPO / "deploy" / "compose.yaml").read_text())
    assert set(stack["services"]) == set(compose["services"])
    for name, svc in stack["services"].items():
        assert "depends_on" not in svc and "restart" not in svc, name
        assert svc["image"].startswith(compose["services"][name]["image"].split(":")[0]), name
        for v in svc.get("volumes", []):
            host = v.split(":")[0]
            assert host.startswith("/") or "/" not in host, (name, v)  # absolute, or a named volume
        assert ("healthcheck" in svc) == ("healthcheck" in compose["services"][name])
    assert stack["services"]["orchestrator"]["deploy"]["restart_policy"]["condition"] == "none"
    worker = stack["services"]["worker"]
    assert worker["deploy"]["replicas"] == 5
    assert worker["deploy"]["placement"]["preferences"] == [{"spread": "node.id"}]
    assert "--run" in stack["services"]["orchestrator"]["command"]
    assert "r1" in stack["services"]["orchestrator"]["command"]
    # compose's `$$` stays escaped for docker stack deploy's own interpolation
    assert "$$(cat /etc/hostname)" in str(worker["healthcheck"]["test"])
    assert Path(stack["services"]["registry"]["volumes"][0].split(":")[0]).is_absolute()
