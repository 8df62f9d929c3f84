"""The router's security profiles (deploy/zenoh/make_secrets.py) on the real zenohd: per-service
access control with user/password identities, and mutual TLS with the same access control by
certificate name. A worker may update only its own identity's worlds, may not serve jobs, and
an unknown password or an unknown certificate authority cannot join."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest
import zenoh
from conftest import BIN_DIR, REPO, free_port
from ikq_sim.proto import scene_pb2

SECRETS = REPO / "deploy" / "zenoh" / "make_secrets.py"


@pytest.fixture(scope="module")
def zenohd_bin() -> str:
    out = subprocess.run(
        ["bash", str(REPO / "deploy" / "zenoh" / "zenohd.sh")],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.strip()


@pytest.fixture(scope="module")
def secrets(tmp_path_factory):
    d = tmp_path_factory.mktemp("secrets")
    port, tls_port = free_port(), free_port()
    subprocess.run(
        [
            sys.executable,
            str(SECRETS),
            str(d),
            "--listen",
            f"tcp/127.0.0.1:{port}",
            "--tls-listen",
            f"tls/127.0.0.1:{tls_port}",
        ],
        check=True,
        capture_output=True,
    )
    return d, f"tcp/127.0.0.1:{port}", f"tls/127.0.0.1:{tls_port}"


def start(cmd, log):
    return subprocess.Popen(cmd, stdout=log.open("w"), stderr=subprocess.STDOUT)


def session(config_file, endpoint):
    c = zenoh.Config.from_file(str(config_file))
    c.insert_json5("mode", '"client"')
    c.insert_json5("connect/endpoints", json.dumps([endpoint]))
    c.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(c)


def wait_for(pred, what, timeout_s=15.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if pred():
            return
        time.sleep(0.2)
    pytest.fail(f"timed out waiting for {what}")


UPDATE = scene_pb2.SceneUpdate(
    replace=True,
    upsert=[scene_pb2.Obstacle(id="b", center_m=[0, 0, 1], half_extents_m=[0.1, 0.1, 0.1])],
).SerializeToString()


def update_ok(s, world) -> bool:
    replies = list(s.get(f"ikq/v1/registry/{world}/update", payload=UPDATE, timeout=2.0))
    return any(r.ok is not None for r in replies)


def registry_up(s) -> bool:
    return any(r.ok for r in s.liveliness().get("ikq/v1/alive/registry/*", timeout=1.0))


@pytest.fixture(params=["usrpwd", "tls"])
def router(request, zenohd_bin, secrets, tmp_path):
    """zenohd with one profile, and the registry joined with its identity; yields
    (config for identity, endpoint)."""
    d, tcp, tls = secrets
    profile = request.param
    router_cfg = d / ("router.json5" if profile == "usrpwd" else "router-tls.json5")
    endpoint = tcp if profile == "usrpwd" else tls

    def cfg(identity):
        suffix = "" if profile == "usrpwd" else "-tls"
        return d / f"client-{identity}{suffix}.json5"

    procs = [start([zenohd_bin, "--config", str(router_cfg)], tmp_path / "zenohd.log")]
    time.sleep(0.5)
    procs.append(
        start(
            [
                str(BIN_DIR / "ikq-registry"),
                "--mode",
                "client",
                "--connect",
                endpoint,
                "--zenoh-config",
                str(cfg("registry")),
            ],
            tmp_path / "registry.log",
        )
    )
    probe = session(cfg("probe"), endpoint)
    wait_for(lambda: registry_up(probe), "the registry's token through the router")
    probe.close()
    yield cfg, endpoint
    for p in procs:
        p.terminate()
        p.wait(5)


def test_a_worker_updates_only_its_own_worlds(router):
    cfg, endpoint = router
    worker, guest = session(cfg("worker"), endpoint), session(cfg("guest"), endpoint)
    try:
        assert update_ok(worker, "worker-host1-7")
        assert update_ok(guest, "guest-host2-9")
        # another identity's world, and a world with no identity's prefix: refused at the router
        assert not update_ok(guest, "worker-host1-7")
        assert not update_ok(worker, "guest-host2-9")
        assert not update_ok(worker, "host1-7")
    finally:
        worker.close()
        guest.close()


def test_publications_reach_their_readers(router):
    """What each service publishes reaches the service that reads it through the router (the
    access control lets a publisher learn of its subscribers): a worker's traces and episode
    events reach the rerun bridge, the registry's scenes reach the corrector."""
    cfg, endpoint = router
    worker, rerun = session(cfg("worker"), endpoint), session(cfg("rerun"), endpoint)
    corrector = session(cfg("corrector"), endpoint)
    try:
        traces, scenes = [], []
        subs = [
            rerun.declare_subscriber("ikq/v1/trace/**", lambda s: traces.append(s)),
            rerun.declare_subscriber("ikq/v1/episode/**", lambda s: traces.append(s)),
            corrector.declare_subscriber("ikq/v1/scene/*", lambda s: scenes.append(s)),
        ]
        time.sleep(0.5)
        pub = worker.declare_publisher("ikq/v1/trace/run1/job1")
        for _ in range(20):
            pub.put(b"sample")
        worker.put("ikq/v1/episode/run1/job1", b"end")
        assert update_ok(worker, "worker-host1-7")  # the registry publishes the new scene
        wait_for(lambda: len(traces) == 21, "21 trace messages at the bridge")
        wait_for(lambda: len(scenes) >= 1, "the scene publication at the corrector")
        assert str(scenes[0].key_expr) == "ikq/v1/scene/worker-host1-7"
        for sub in subs:
            sub.undeclare()
    finally:
        for s in (worker, rerun, corrector):
            s.close()


def test_a_worker_cannot_serve_jobs_or_publish_scenes(router):
    cfg, endpoint = router
    worker, orch = session(cfg("worker"), endpoint), session(cfg("orchestrator"), endpoint)
    other, corrector = session(cfg("guest"), endpoint), session(cfg("corrector"), endpoint)
    try:
        # a worker impersonating the orchestrator: another worker's results never reach it
        key = "ikq/v1/jobs/run1/result"
        fake = worker.declare_queryable(key, lambda q: q.reply(q.key_expr, b"forged"))
        time.sleep(0.3)
        assert not [r for r in other.get(key, payload=b"r", timeout=1.0) if r.ok is not None]
        fake.undeclare()
        # the real orchestrator's queryable is reached by the same worker
        real = orch.declare_queryable(key, lambda q: q.reply(q.key_expr, b"ack"))
        time.sleep(0.3)
        got = [r.ok.payload.to_bytes() for r in other.get(key, payload=b"r", timeout=2.0) if r.ok]
        assert got == [b"ack"]
        real.undeclare()
        # a worker publishing a scene never reaches the corrector's subscription
        seen = []
        sub = corrector.declare_subscriber("ikq/v1/scene/*", lambda s: seen.append(s))
        time.sleep(0.3)
        worker.put("ikq/v1/scene/worker-host1-7", b"forged")
        time.sleep(0.5)
        assert seen == []
        sub.undeclare()
    finally:
        for s in (worker, orch, other, corrector):
            s.close()


def test_unknown_credentials_cannot_join(router, tmp_path):
    cfg, endpoint = router
    doc = cfg("worker").read_text()
    if "usrpwd" in doc:
        bad = tmp_path / "bad.json5"
        body = json.loads(doc[doc.index("{") :])
        body["transport"]["auth"]["usrpwd"]["password"] = "wrong"
        bad.write_text(json.dumps(body))
    else:
        # a certificate from another authority
        other = tmp_path / "other"
        subprocess.run(
            [sys.executable, str(SECRETS), str(other), "--workers", "worker"],
            check=True,
            capture_output=True,
        )
        bad = other / "client-worker-tls.json5"
    try:
        s = session(bad, endpoint)
    except Exception:  # noqa: BLE001 - zenoh raises a plain ZError: refused when opening
        return
    try:  # some versions open the session and refuse at the first exchange instead
        assert not update_ok(s, "worker-host1-7"), "joined with unknown credentials"
    finally:
        s.close()
