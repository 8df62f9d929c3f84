"""The router's security profiles (deploy/zenoh/make_secrets.py) on the real zenohd: per-service
access control with user/password identities, and mutual TLS with the same access control by
certificate name. A worker identity X may update only its own worlds "X.*", publish traces and
episode events and announce itself only as "X.*" (also against an identity "X-b" whose name
starts with X), may not serve jobs, and an unknown password or an unknown certificate authority
cannot join. The secrets come as one directory per identity, 0600 files in 0700 directories,
without the CA's key."""

from __future__ import annotations

import json
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh
from conftest import BIN_DIR, REPO, free_port
from ikq_sim import keys
from ikq_sim.proto import scene_pb2

SECRETS = REPO / "deploy" / "zenoh" / "make_secrets.py"
# "worker-b" starts with "worker": the identity "worker" must still not reach its names
WORKERS = ("worker", "guest", "worker-b")
SERVICES = ("registry", "corrector", "orchestrator", "rerun", "probe")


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
            "--workers",
            *WORKERS,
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
    replies = list(s.get(keys.scene_update(world), payload=UPDATE, timeout=2.0))
    return any(r.ok is not None for r in replies)


def registry_up(s) -> bool:
    return any(r.ok for r in s.liveliness().get(keys.alive_all("registry"), timeout=1.0))


def workers_alive(s) -> set[str]:
    replies = s.liveliness().get(keys.alive_all("worker"), timeout=1.0)
    return {str(r.ok.key_expr).rsplit("/", 1)[-1] for r in replies if r.ok is not None}


@pytest.fixture(params=["usrpwd", "tls"])
def router(request, zenohd_bin, secrets, tmp_path):
    """zenohd with one profile, and the registry joined with its identity; yields
    (config for identity, endpoint)."""
    d, tcp, tls = secrets
    profile = request.param
    router_cfg = d / "router" / ("router.json5" if profile == "usrpwd" else "router-tls.json5")
    endpoint = tcp if profile == "usrpwd" else tls

    def cfg(identity):
        return d / identity / ("client.json5" if profile == "usrpwd" else "client-tls.json5")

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
    # SEC-20
    cfg, endpoint = router
    worker, guest = session(cfg("worker"), endpoint), session(cfg("guest"), endpoint)
    other = session(cfg("worker-b"), endpoint)
    try:
        # another identity's world, also of one whose name starts with "worker", and worlds
        # with no identity's scope: refused at the router
        assert not update_ok(worker, "worker-b-host3-1")
        assert not update_ok(worker, "worker-b.host3-1")
        assert not update_ok(worker, "worker-host1-7")
        assert not update_ok(worker, "guest.host2-9")
        assert not update_ok(guest, "worker.host1-7")
        assert not update_ok(worker, "host1-7")
        # each identity's own
        assert update_ok(worker, "worker.host1-7")
        assert update_ok(guest, "guest.host2-9")
        assert update_ok(other, "worker-b.host3-1")
    finally:
        for s in (worker, guest, other):
            s.close()


def test_a_worker_announces_itself_only_as_its_own_identity(router):
    # SEC-21
    cfg, endpoint = router
    worker, guest = session(cfg("worker"), endpoint), session(cfg("guest"), endpoint)
    probe = session(cfg("probe"), endpoint)
    try:
        forged = ["guest.host2-9", "worker-b.host3-1", "worker-b-host3-1", "host1-7"]
        tokens = [worker.liveliness().declare_token(keys.alive("worker", i)) for i in forged]
        tokens.append(worker.liveliness().declare_token(keys.alive("worker", "worker.host1-7")))
        tokens.append(guest.liveliness().declare_token(keys.alive("worker", "guest.host2-1")))
        wait_for(lambda: {"worker.host1-7", "guest.host2-1"} <= workers_alive(probe), "tokens")
        assert workers_alive(probe) == {"worker.host1-7", "guest.host2-1"}
        for t in tokens:
            t.undeclare()
    finally:
        for s in (worker, guest, probe):
            s.close()


def test_a_worker_sees_whether_the_registry_is_alive_and_no_other_worker(router):
    """A worker leases jobs only once registry and corrector are alive (their liveliness
    tokens); the router answers it about those two and nothing else of alive/**."""
    cfg, endpoint = router
    worker, guest = session(cfg("worker"), endpoint), session(cfg("guest"), endpoint)
    probe = session(cfg("probe"), endpoint)
    try:
        token = guest.liveliness().declare_token(keys.alive("worker", "guest.host2-1"))
        wait_for(lambda: "guest.host2-1" in workers_alive(probe), "the guest's token")
        assert registry_up(worker)
        assert workers_alive(worker) == set()
        token.undeclare()
    finally:
        for s in (worker, guest, probe):
            s.close()


def test_a_worker_publishes_traces_only_as_its_own_identity(router):
    """SEC-22: the publisher chunk of `trace/<run>/<job>/<publisher>` and `episode/...` is the
    worker's id: the router forwards only the identity's own (`X.*`) to the bridge."""
    cfg, endpoint = router
    worker, rerun = session(cfg("worker"), endpoint), session(cfg("rerun"), endpoint)
    try:
        got = []
        subs = [
            rerun.declare_subscriber(k, lambda s: got.append(str(s.key_expr)))
            for k in (keys.trace_all(), keys.episode_events_all())
        ]
        time.sleep(0.5)
        for publisher in ("guest.host2-9", "worker-b.host3-1", "host1-7", "worker.host1-7"):
            worker.put(keys.trace_from("run1", "job1", publisher), b"sample")
            worker.put(keys.episode_events_from("run1", "job1", publisher), b"end")
        # a wildcard that covers other identities' keys is not the identity's own either
        worker.put(keys.trace("run1", "job2"), b"sample")
        mine = [keys.trace_from("run1", "job1", "worker.host1-7")]
        mine.append(keys.episode_events_from("run1", "job1", "worker.host1-7"))
        wait_for(lambda: len(got) >= 2, "the worker's own trace and episode event")
        time.sleep(0.5)
        assert sorted(got) == sorted(mine)
        for sub in subs:
            sub.undeclare()
    finally:
        worker.close()
        rerun.close()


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
            rerun.declare_subscriber(keys.trace_all(), lambda s: traces.append(s)),
            rerun.declare_subscriber(keys.episode_events_all(), lambda s: traces.append(s)),
            corrector.declare_subscriber(keys.scene_changes_all(), lambda s: scenes.append(s)),
        ]
        time.sleep(0.5)
        pub = worker.declare_publisher(keys.trace_from("run1", "job1", "worker.host1-7"))
        for _ in range(20):
            pub.put(b"sample")
        worker.put(keys.episode_events_from("run1", "job1", "worker.host1-7"), b"end")
        assert update_ok(worker, "worker.host1-7")  # the registry publishes the new scene
        wait_for(lambda: len(traces) == 21, "21 trace messages at the bridge")
        wait_for(lambda: len(scenes) >= 1, "the scene publication at the corrector")
        assert str(scenes[0].key_expr) == keys.scene_changes("worker.host1-7")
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
        key = keys.job_result("run1", "guest.h-1")
        fake = worker.declare_queryable(key, lambda q: q.reply(q.key_expr, b"forged"))
        time.sleep(0.3)
        assert not [r for r in other.get(key, payload=b"r", timeout=1.0) if r.ok is not None]
        fake.undeclare()
        # the real orchestrator's queryables (every worker's keys) are reached by the worker
        real = [
            orch.declare_queryable(k("run1"), lambda q: q.reply(q.key_expr, b"ack"))
            for k in (keys.job_leases, keys.job_renewals, keys.job_results)
        ]
        time.sleep(0.3)

        def answered(who, key):
            return [
                r.ok.payload.to_bytes() for r in who.get(key, payload=b"r", timeout=1.5) if r.ok
            ]

        assert answered(other, key) == [b"ack"]
        assert answered(other, keys.job_lease_any("guest.h-1")) == [b"ack"]
        # ... but only as one of its own identity's ids (SEC-9: leases are capped per identity)
        for job_key in (keys.job_lease, keys.job_renew, keys.job_result):
            assert answered(worker, job_key("run1", "worker.h-1")) == [b"ack"]
            assert answered(worker, job_key("run1", "guest.h-1")) == []
        assert answered(worker, keys.job_lease_any("worker-b.h-1")) == []
        for q in real:
            q.undeclare()
        # a worker publishing a scene never reaches the corrector's subscription
        seen = []
        sub = corrector.declare_subscriber(keys.scene_changes_all(), lambda s: seen.append(s))
        time.sleep(0.3)
        worker.put(keys.scene_changes("worker.host1-7"), b"forged")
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
        bad = other / "worker" / "client-tls.json5"
    try:
        s = session(bad, endpoint)
    except Exception:  # noqa: BLE001 - zenoh raises a plain ZError: refused when opening
        return
    try:  # some versions open the session and refuse at the first exchange instead
        assert not update_ok(s, "worker.host1-7"), "joined with unknown credentials"
    finally:
        s.close()


def public_key(kind: str, path: Path) -> str:
    """The public key of a certificate (kind "x509") or of a private key (kind "pkey")."""
    args = ["x509", "-pubkey", "-noout"] if kind == "x509" else ["pkey", "-pubout"]
    out = subprocess.run(["openssl", *args, "-in", str(path)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_each_identity_gets_only_its_own_files(secrets):
    # SEC-23
    """What compose mounts into each container is one of these directories: it holds that
    identity's configs, key and certificate and the CA's certificate, nothing of any other
    identity, never the CA's key; files 0600, directories 0700."""
    d, _, _ = secrets
    ident = [*SERVICES, *WORKERS]
    assert sorted(p.name for p in d.iterdir()) == sorted(["router", *ident])
    assert stat.S_IMODE(d.stat().st_mode) == 0o700
    expected = {
        i: {"client.json5", "client-tls.json5", f"{i}.pem", f"{i}-key.pem", "ca.pem"} for i in ident
    }
    expected["router"] = {
        "router.json5",
        "router-tls.json5",
        "users.txt",
        "router.pem",
        "router-key.pem",
        "ca.pem",
    }
    for i in ("registry", "corrector"):  # their shared scene key, nobody else's
        expected[i].add("scene.key")
    key = (d / "registry" / "scene.key").read_text()
    assert key == (d / "corrector" / "scene.key").read_text() and len(key.strip()) == 64
    ca = public_key("x509", d / "router" / "ca.pem")
    for name, files in expected.items():
        sub = d / name
        assert stat.S_IMODE(sub.stat().st_mode) == 0o700, name
        assert {p.name for p in sub.iterdir()} == files, name
        for f in sub.iterdir():
            assert f.is_file() and stat.S_IMODE(f.stat().st_mode) == 0o600, f
            # configs name only files of their own directory
            if f.suffix == ".json5":
                paths = [w.strip('",') for w in f.read_text().split() if w.startswith('"/')]
                assert all(Path(p).parent == d.resolve() / name for p in paths), (f, paths)
        # its one private key is its own certificate's, not the CA's
        own = public_key("pkey", sub / f"{name}-key.pem")
        assert own == public_key("x509", sub / f"{name}.pem") != ca, name
        assert (sub / "ca.pem").read_text() == (d / "router" / "ca.pem").read_text()
        for f in sub.iterdir():
            if "PRIVATE KEY" in f.read_text() and f.name != f"{name}-key.pem":
                pytest.fail(f"{f} holds a private key that is not {name}'s")
    users = (d / "router" / "users.txt").read_text().split()
    assert sorted(u.split(":")[0] for u in users) == sorted(ident)
    for i in ident:  # each client config holds its own password and no other
        doc = (d / i / "client.json5").read_text()
        assert [u for u in users if u.split(":")[1] in doc] == [
            u for u in users if u.startswith(f"{i}:")
        ]


def test_worker_identities_that_could_collide_are_refused(tmp_path):
    # SEC-20
    for bad in ("worker.b", "Worker", "probe", "router", "_w", "w/x", "w*"):
        out = subprocess.run(
            [sys.executable, str(SECRETS), str(tmp_path / "s"), "--no-tls", "--workers", bad],
            capture_output=True,
            text=True,
        )
        assert out.returncode == 2 and "invalid worker identities" in out.stderr, bad
