"""End-to-end tests across real processes: the Rust services and Python workers, wired over
Zenoh on loopback. The test process holds the hub session every process connects to (and uses
it to query the services and watch traces), so any service can be killed and restarted.

Binaries: IKQ_BIN_DIR, else ${CARGO_TARGET_DIR:-target}/debug; the worker: .venv/bin/ikq-worker.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BIN_DIR = Path(
    os.environ.get("IKQ_BIN_DIR")
    or Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target")) / "debug"
)
WORKER = Path(os.environ.get("IKQ_WORKER_BIN", REPO / ".venv" / "bin" / "ikq-worker"))
FIXTURES = Path(__file__).resolve().parent / "fixtures"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def open_hub(endpoint: str):
    from ikq_sim.net import open_session

    args = argparse.Namespace(
        mode="peer",
        connect=[],
        listen=[endpoint],
        zenoh_config=None,
        multicast_scouting=False,
    )
    return open_session(args)


class System:
    """Processes of one test, each logging to <tmp>/<name>.log, all connected to the hub."""

    def __init__(self, tmp: Path, session, endpoint: str):
        self.tmp = tmp
        self.session = session
        self.endpoint = endpoint
        self.procs: dict[str, subprocess.Popen] = {}

    @property
    def flags(self) -> list[str]:
        return [
            "--mode",
            "peer",
            "--connect",
            self.endpoint,
            "--listen",
            "tcp/127.0.0.1:0",
        ]

    def start(self, name: str, argv: list[str], wait_for: str | None = None):
        log = (self.tmp / f"{name}.log").open("ab")
        env = dict(os.environ, RUST_LOG=os.environ.get("RUST_LOG", "info"))
        self.procs[name] = subprocess.Popen(
            argv + self.flags, stdout=log, stderr=subprocess.STDOUT, env=env
        )
        if wait_for:
            self.wait_alive(wait_for, name)
        return self.procs[name]

    def registry(self, *extra: str):
        return self.start("registry", [str(BIN_DIR / "ikq-registry"), *extra], "registry")

    def corrector(self, *extra: str, name: str = "corrector"):
        return self.start(name, [str(BIN_DIR / "ikq-corrector"), "serve", *extra], "corrector")

    def orchestrator(self, experiment: Path, run: str, out: Path):
        return self.start(
            "orchestrator",
            [
                str(BIN_DIR / "ikq-orchestrator"),
                "serve",
                "--experiment",
                str(experiment),
                "--run",
                run,
                "--out",
                str(out),
                "--no-progress",
            ],
            "orchestrator",
        )

    def worker(self, name: str, run: str):
        return self.start(name, [str(WORKER), "--run", run, "--worker-id", name])

    def wait_alive(self, service: str, name: str, timeout_s: float = 60.0) -> None:
        from ikq_sim import keys

        # The token of this very process (ids end in -<pid>): a killed predecessor's token may
        # linger until the hub notices the closed connection.
        proc = self.procs[name]
        suffix = f"-{proc.pid}"
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            if any(
                r.ok is not None and str(r.ok.key_expr).endswith(suffix)
                for r in self.session.liveliness().get(keys.alive_all(service), timeout=0.5)
            ):
                return
            if proc.poll() is not None:
                pytest.fail(f"{name} exited ({proc.returncode}): {self.log(name)}")
            time.sleep(0.05)
        pytest.fail(f"{service} not alive after {timeout_s} s: {self.log(name)}")

    def kill(self, name: str) -> None:
        proc = self.procs.pop(name)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)

    def wait(self, name: str, timeout_s: float) -> int:
        try:
            return self.procs[name].wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{name} still running after {timeout_s} s: {self.log(name)}")

    def log(self, name: str) -> str:
        p = self.tmp / f"{name}.log"
        return p.read_text(errors="replace")[-3000:] if p.exists() else "(no log)"

    def stop(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.terminate()
        for proc in self.procs.values():
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()


class Traces:
    """Collects every trace sample published on the hub."""

    def __init__(self, session):
        from ikq_sim import keys
        from ikq_sim.proto import trace_pb2

        self.samples = []
        self.lock = threading.Lock()

        def on_sample(sample):
            msg = trace_pb2.TraceSample.FromString(sample.payload.to_bytes())
            with self.lock:
                self.samples.append(msg)

        self.sub = session.declare_subscriber(keys.trace_all(), on_sample)

    def snapshot(self):
        with self.lock:
            return list(self.samples)

    def wait_for(self, pred, timeout_s: float, what: str):
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            if pred(self.snapshot()):
                return
            time.sleep(0.05)
        pytest.fail(f"timed out waiting for {what}")


@pytest.fixture
def system(tmp_path):
    for b in ("ikq-registry", "ikq-corrector", "ikq-orchestrator"):
        if not (BIN_DIR / b).is_file():
            pytest.fail(f"{BIN_DIR / b} not built: run `cargo build` (or set IKQ_BIN_DIR)")
    if not WORKER.is_file():
        pytest.fail(f"{WORKER} missing: run scripts/setup.sh")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    session = open_hub(endpoint)
    sys_ = System(tmp_path, session, endpoint)
    yield sys_
    sys_.stop()
    session.close()


def write_experiment(path: Path, **fields) -> Path:
    lines = []
    for k, v in fields.items():
        if isinstance(v, str):
            lines.append(f'{k} = "{v}"')
        elif isinstance(v, list):
            items = ", ".join(f'"{x}"' if isinstance(x, str) else str(x) for x in v)
            lines.append(f"{k} = [{items}]")
        else:
            lines.append(f"{k} = {v}")
    path.write_text("\n".join(lines) + "\n")
    return path


def orchestrator_run(exp: Path, out: Path, *flags: str, workers: int = 2):
    """`ikq-orchestrator run` on an experiment file (no progress bar), its runs' private state
    in `state/` beside `out`; returns the process."""
    return subprocess.run(
        [
            str(BIN_DIR / "ikq-orchestrator"),
            "run",
            "--experiment",
            str(exp),
            "--workers",
            str(workers),
            "--out",
            str(out),
            "--no-progress",
            "--state-dir",
            str(out.parent / "state"),
            *flags,
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )
