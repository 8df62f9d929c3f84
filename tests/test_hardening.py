"""The services under attack, across real processes (docs/safety.md, SEC-n and REL-n): messages
a mistaken or hostile client can send may not stop, stall, crash or fool a service."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time

import pytest
from conftest import BIN_DIR, write_experiment
from ikq_sim import keys
from ikq_sim.proto import correction_pb2, error_pb2, jobs_pb2, params_pb2, scene_pb2
from ikq_sim.remote import ServiceError, World, query
from test_system_services import Q0, eef_position, raw_correct

E = error_pb2
SCENE_KEY = "ab" * 32


def correction(world: str, version: int, **params) -> bytes:
    return correction_pb2.CorrectionRequest(
        world=world,
        scene_version=version,
        q0_rad=Q0,
        qd0_rad_s=[0.0] * 7,
        q1_rad=[q + 0.05 for q in Q0],
        params=params_pb2.CorrectorParams(**params),
    ).SerializeToString()


def timed_error(session, payload: bytes, timeout_s: float = 5.0):
    """(error or None, seconds) of one correction query."""
    t0 = time.monotonic()
    try:
        raw_correct_timeout(session, payload, timeout_s)
        return None, time.monotonic() - t0
    except ServiceError as e:
        return e, time.monotonic() - t0


def raw_correct_timeout(session, payload: bytes, timeout_s: float):
    return query(session, keys.correct(), payload, correction_pb2.CorrectionReply, timeout_s)


def boxes(n: int, seed: int = 1) -> list[dict]:
    """n small boxes scattered around the arm's workspace (some touch the arm)."""
    import random

    rng = random.Random(seed)
    return [
        {
            "id": f"b{i}",
            "center_m": [rng.uniform(-0.6, 0.2), rng.uniform(-0.4, 0.4), rng.uniform(1.0, 1.5)],
            "half_extents_m": [0.01, 0.01, 0.01],
        }
        for i in range(n)
    ]


def in_threads(fns):
    out = [None] * len(fns)

    def run(i, f):
        out[i] = f()

    threads = [threading.Thread(target=run, args=(i, f)) for i, f in enumerate(fns)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    return out


def corrector_alive(session) -> bool:
    replies = session.liveliness().get(keys.alive_all("corrector"), timeout=0.5)
    return any(r.ok is not None for r in replies)


def test_sec1_absurd_controllers_get_a_typed_error_at_once_and_others_are_served(system):
    """kp = 1e80 used to hang the matrix exponential (two such requests stopped the corrector
    for good); kp = 1e-300 and a damping ratio of 1e10 panicked on NaN in a clamp."""
    s = system.session
    system.registry()
    system.corrector()
    v = World(s, "w-sec1").sync([])
    hostile = [
        dict(tracking_model="pd", controller_kp=1e80),
        dict(tracking_model="pd", controller_kp=1e80),
        dict(tracking_model="pd", controller_kp=1e-300),
        dict(tracking_model="pd", controller_damping_ratio=1e10),
    ]
    calls = [lambda p=p: timed_error(s, correction("w-sec1", v, **p)) for p in hostile]
    calls.append(lambda: timed_error(s, correction("w-sec1", v)))
    results = in_threads(calls)
    for (err, took), params in zip(results[:-1], hostile, strict=True):
        assert err is not None and err.code == E.ERROR_CODE_INVALID_ARGUMENT, (params, err)
        assert err.field.startswith("params.controller_"), err
        assert took < 1.0, (params, took)
    err, took = results[-1]
    print(
        f"SEC-1: hostile answered in {max(t for _, t in results[:-1]):.3f} s, "
        f"normal in {took:.3f} s"
    )
    assert err is None and took < 0.5, (err, took)
    # Still up, still healthy, and the ranges are what `ikq-corrector params` says.
    assert corrector_alive(s)
    doc = json.loads(
        subprocess.run(
            [str(BIN_DIR / "ikq-corrector"), "params"], capture_output=True, text=True, check=True
        ).stdout
    )
    kp = next(r for r in doc["ranges"] if r["name"] == "controller_kp")
    assert kp["range"]["max"] == 1e4 and doc["defaults"]["controller_kp"] == 50.0


def test_safe14_an_obstacle_faster_than_its_bound_is_refused_through_the_registry(system):
    """Issue 34: a box measured at 10 m/s across the gripper (inside the field's 10 m/s range)
    was stored, and the corrector answered OK with every point certified while the box, moving
    as measured, was 9 cm into the gripper. Now the corrector refuses it, naming the velocity,
    unless the obstacle declares a bound that holds it; a velocity above its own declared bound
    never reaches a scene."""
    s = system.session
    system.registry()
    system.corrector()
    eef = eef_position(s)
    box = {
        "id": "fast",
        "center_m": [eef[0], eef[1] + 0.2, eef[2]],
        "half_extents_m": [0.05, 0.05, 0.05],
        "velocity_m_s": [0.0, -10.0, 0.0],
    }
    world = World(s, "w-fast")
    err, _ = timed_error(s, correction("w-fast", world.sync([box])))
    assert err is not None and err.code == E.ERROR_CODE_INVALID_ARGUMENT, err
    assert err.field == "scene.obstacles[0].velocity_m_s", err
    err, _ = timed_error(s, correction("w-fast", world.sync([box | {"max_speed_m_s": 10.0}])))
    assert err is None, err
    with pytest.raises(ServiceError, match="velocity_m_s"):
        world.sync([box | {"max_speed_m_s": 5.0}])


def test_sec2_boxes_outside_their_range_never_reach_a_scene(system):
    """A box with half-extents 1e154 used to be stored and to panic parry on every later
    correction of its world."""
    s = system.session
    system.registry()
    system.corrector()
    world = World(s, "w-sec2")
    upd = keys.scene_update("w-sec2")
    for field, obstacle in [
        (
            "upsert[0].half_extents_m[0]",
            scene_pb2.Obstacle(id="huge", center_m=[0, 0, 1], half_extents_m=[1e154, 0.1, 0.1]),
        ),
        (
            "upsert[0].center_m[2]",
            scene_pb2.Obstacle(id="far", center_m=[0, 0, 1e5], half_extents_m=[0.1, 0.1, 0.1]),
        ),
    ]:
        with pytest.raises(ServiceError) as e:
            query(
                s,
                upd,
                scene_pb2.SceneUpdate(upsert=[obstacle]).SerializeToString(),
                scene_pb2.Scene,
                5.0,
            )
        assert e.value.code == E.ERROR_CODE_INVALID_ARGUMENT and e.value.field == field
    v = world.sync([{"id": "ok", "center_m": [0.3, 0.3, 0.9], "half_extents_m": [0.05] * 3}])
    assert raw_correct(s, correction("w-sec2", v)).status == correction_pb2.CORRECTION_STATUS_OK


def test_sec3_heavy_requests_are_bounded_and_do_not_starve_ordinary_ones(system):
    """256 obstacles, influence 1 m, 10 halvings and a long horizon took 3 s each, and an
    ordinary request behind two of them waited 7 s."""
    s = system.session
    system.registry()
    system.corrector()
    crowded = World(s, "w-crowded").sync(boxes(256))
    plain = World(s, "w-plain").sync([])
    over = dict(influence_m=1.0, max_shrinks=10, t1_s=5.0, dt_s=0.025)
    err, took = timed_error(s, correction("w-crowded", crowded, **over))
    assert err.code == E.ERROR_CODE_INVALID_ARGUMENT and err.field == "params", err
    assert "work units" in str(err) and took < 1.0
    heavy = dict(influence_m=1.0, max_shrinks=10)
    calls = [lambda: timed_error(s, correction("w-crowded", crowded, **heavy)) for _ in range(4)]
    # The ordinary requests arrive while the heavy ones are being solved.
    calls += [
        lambda i=i: (time.sleep(0.1 + 0.1 * i), timed_error(s, correction("w-plain", plain)))[1]
        for i in range(3)
    ]
    results = in_threads(calls)
    for err, took in results[:4]:
        # Solved, or cut at the deadline (0.5 s) and answered UNAVAILABLE; never much later.
        assert err is None or err.code == E.ERROR_CODE_UNAVAILABLE, err
        assert took < 1.5, took
    print(
        "SEC-3: heavy answered in at most "
        f"{max(t for _, t in results[:4]):.3f} s "
        f"({sum(e is None for e, _ in results[:4])} solved), "
        f"ordinary in at most {max(t for _, t in results[4:]):.3f} s"
    )
    for err, took in results[4:]:
        assert err is None, err
        assert took < 0.5, took


def test_sec4_oversized_payloads_are_refused(system):
    s = system.session
    system.registry()
    system.corrector()
    big = correction_pb2.CorrectionRequest(world="w", scene_version=1, q0_rad=[0.0] * 20_000)
    err, _ = timed_error(s, big.SerializeToString())
    assert err.code == E.ERROR_CODE_INVALID_ARGUMENT and err.field == "payload", err


def test_sec6_forged_scenes_never_reach_a_correction(system, tmp_path):
    """Two forged puts used to make the corrector certify 23 mm for a path 8.6 mm inside a
    box: it cached any publication, by the payload's world, at any other version."""
    key = tmp_path / "scene.key"
    key.write_text(SCENE_KEY + "\n")
    s = system.session
    system.registry("--scene-key", str(key))
    system.corrector("--scene-key", str(key))
    x, y, z = eef_position(s)
    # 1.8 cm below the peg tip: the closest pair of every genuine correction.
    probe = {
        "id": "probe",
        "center_m": [x, y, z - 0.102 - 0.018 - 0.03],
        "half_extents_m": [0.06, 0.06, 0.03],
    }
    v = World(s, "w-sec6").sync([probe])
    genuine = raw_correct(s, correction("w-sec6", v))
    assert "probe" in genuine.closest_pair
    forged_key = keys.scene_changes("w-sec6")
    for version, sign in [(v + 1, b""), (v, b""), (v, b"\x00" * 32)]:
        forged = scene_pb2.Scene(world="w-sec6", version=version, obstacles=[], signature=sign)
        s.put(forged_key, forged.SerializeToString())
    # Also a forged world name under a real world's key, and a fake snapshot queryable.
    s.put(forged_key, scene_pb2.Scene(world="other", version=v + 5).SerializeToString())
    fake = scene_pb2.Scene(world="w-sec6", version=v + 1).SerializeToString()
    fake_snapshots = s.declare_queryable(
        keys.scene_snapshot("w-sec6"), lambda q: q.reply(q.key_expr, fake)
    )
    time.sleep(0.3)
    again = raw_correct(s, correction("w-sec6", v))
    assert again.closest_pair == genuine.closest_pair
    assert again.min_distance_m == genuine.min_distance_m
    # Asking for the forged newer version: never answered from the forgery.
    err, _ = timed_error(s, correction("w-sec6", v + 1))
    assert err is not None and err.code in (
        E.ERROR_CODE_SCENE_VERSION_MISMATCH,
        E.ERROR_CODE_UNAVAILABLE,
    ), err
    fake_snapshots.undeclare()
    assert "ignoring a scene the registry did not sign" in system.log("corrector")


def test_sec8_a_stalled_subscriber_does_not_stall_the_registry(system, tmp_path):
    """The registry published with congestion control Block from its only loop, so one
    subscriber that stopped reading stalled every update for seconds."""
    s = system.session
    system.registry()
    reader = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time, zenoh; c = zenoh.Config(); "
            "c.insert_json5('mode', '\"peer\"'); "
            "c.insert_json5('scouting/multicast/enabled', 'false'); "
            f"c.insert_json5('connect/endpoints', '[\"{system.endpoint}\"]'); "
            "s = zenoh.open(c); "
            f"sub = s.declare_subscriber('{keys.scene_changes_all()}', lambda x: time.sleep(10)); "
            "print('ready', flush=True); time.sleep(600)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert reader.stdout.readline().strip() == "ready"
        time.sleep(0.5)
        reader.send_signal(signal.SIGSTOP)
        world = World(s, "w-sec8", timeout_s=5.0)
        many = boxes(200)
        times = []
        for i in range(300):
            many[0]["center_m"][0] = 0.001 * i - 0.3
            t0 = time.monotonic()
            world.sync(many)
            times.append(time.monotonic() - t0)
        times.sort()
        print(
            f"SEC-8: 300 updates behind a stalled subscriber: p50 {times[150]:.4f} s, "
            f"max {times[-1]:.4f} s"
        )
        assert times[len(times) // 2] < 0.05 and times[-1] < 1.0, (times[150], times[-1])
    finally:
        reader.send_signal(signal.SIGCONT)
        reader.kill()
        reader.wait()


def rss_mb(pid: int) -> float:
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return math.nan


def test_sec8_ten_thousand_worlds_stay_bounded(system, tmp_path):
    """10^5 worlds used to take 182 MB in the registry and 207 MB in the corrector's cache;
    the cache now holds at most cache_max_worlds (here 1000) and 10^4 small worlds stay small."""
    cfg = tmp_path / "corrector.toml"
    cfg.write_text("cache_max_worlds = 1000\n")
    s = system.session
    registry = system.registry()
    corrector = system.corrector("--config", str(cfg))
    update = scene_pb2.SceneUpdate(
        replace=True,
        upsert=[scene_pb2.Obstacle(id="b", center_m=[0.3, 0.3, 0.9], half_extents_m=[0.05] * 3)],
    ).SerializeToString()
    for i in range(10_000):
        query(s, keys.scene_update(f"many.{i}"), update, scene_pb2.Scene, 5.0)
    time.sleep(1.0)
    reg_mb, corr_mb = rss_mb(registry.pid), rss_mb(corrector.pid)
    print(f"10^4 worlds: registry RSS {reg_mb:.1f} MB, corrector RSS {corr_mb:.1f} MB")
    assert reg_mb < 100 and corr_mb < 100, (reg_mb, corr_mb)
    system.stop()
    assert "cached_worlds=1000" in system.log("corrector"), system.log("corrector")


def test_sec2_the_watchdog_withdraws_the_token_and_sigterm_always_stops(system, tmp_path):
    """A service that cannot answer must not look healthy: with its only solver thread busy
    beyond the watchdog's time the corrector withdraws its token, and takes it back after."""
    cfg = tmp_path / "corrector.toml"
    cfg.write_text(
        "solve_threads = 1\nwatchdog_s = 0.5\ndeadline_s = 60.0\nmax_work_units = 10000000\n"
    )
    s = system.session
    system.registry()
    proc = system.corrector("--config", str(cfg))
    crowded = World(s, "w-busy").sync(boxes(256))
    slow = correction("w-busy", crowded, influence_m=1.0, max_shrinks=10, t1_s=5.0, dt_s=0.025)
    for _ in range(2):
        s.get(keys.correct(), payload=slow, timeout=60.0)
    t0 = time.monotonic()
    while corrector_alive(s):
        assert time.monotonic() - t0 < 5.0, "the token stayed up while no solve finished"
        time.sleep(0.1)
    # SIGTERM stops it within a second although its solver thread is still busy.
    proc.send_signal(signal.SIGTERM)
    t0 = time.monotonic()
    proc.wait(timeout=5)
    assert time.monotonic() - t0 < 1.0
    system.procs.pop("corrector")


def baseline_run(system, tmp_path, run: str, episodes: int):
    """Registry, corrector and `ikq-orchestrator serve` for a short far-away baseline run;
    returns the experiment file and the output directory (no worker yet)."""
    exp = write_experiment(
        tmp_path / "e.toml", name=run, episodes=episodes, modes=["baseline"], scenarios=["far-away"]
    )
    system.registry()
    system.corrector()
    out = tmp_path / "out"
    system.orchestrator(exp, run, out)
    return exp, out


def read_rows(out):
    with (out / "episodes.csv").open() as f:
        return list(csv.DictReader(f))


def test_sec9_only_lease_holders_count_and_an_error_fails_one_job_not_the_run(system, tmp_path):
    """Results for jobs never leased used to be counted, one forged error ended the whole run,
    and renewals ignored the worker."""
    s = system.session
    _, out = baseline_run(system, tmp_path, "sec9", episodes=2)

    def ask(key, msg, reply_type):
        return query(s, key, msg.SerializeToString(), reply_type, 5.0)

    # A forged result and a forged error for predictable job ids, without a lease.
    lease = ask(
        keys.job_lease("sec9", "mallory"),
        jobs_pb2.LeaseRequest(worker_id="mallory"),
        jobs_pb2.LeaseReply,
    ).lease
    job = lease.job
    # A request counts only as the worker its key names (behind the router: the caller's own
    # identity's ids), so mallory cannot lease, renew or report as alice.
    with pytest.raises(ServiceError) as e:
        ask(
            keys.job_lease("sec9", "mallory"),
            jobs_pb2.LeaseRequest(worker_id="alice"),
            jobs_pb2.LeaseReply,
        )
    assert e.value.code == E.ERROR_CODE_INVALID_ARGUMENT and e.value.field == "worker_id"
    others = [j for j in (f"far-away--baseline--e{i}" for i in range(2)) if j != job.job_id]
    for forged in [
        jobs_pb2.JobResult(
            lease_id="sec9-1",
            job_id=job.job_id,
            worker_id="someone",
            episode=jobs_pb2.EpisodeResult(episode=job.episode, seed=job.seed, steps=1),
        ),
        jobs_pb2.JobResult(lease_id="sec9-2", job_id=job.job_id, worker_id="x", error="stop"),
    ]:
        with pytest.raises(ServiceError) as e:
            ask(keys.job_result("sec9", forged.worker_id), forged, jobs_pb2.ResultAck)
        assert e.value.code == E.ERROR_CODE_UNKNOWN_LEASE, e.value
    # Someone else's lease, under another worker id: not renewable, not completable.
    with pytest.raises(ServiceError):
        ask(
            keys.job_renew("sec9", "eve"),
            jobs_pb2.RenewRequest(lease_id=lease.lease_id, worker_id="eve"),
            jobs_pb2.RenewReply,
        )
    # Out of range, from the holder itself.
    bad = jobs_pb2.JobResult(
        lease_id=lease.lease_id,
        job_id=job.job_id,
        worker_id="mallory",
        episode=jobs_pb2.EpisodeResult(
            episode=job.episode, seed=job.seed, steps=10, uncorrected_steps=999
        ),
    )
    with pytest.raises(ServiceError) as e:
        ask(keys.job_result("sec9", "mallory"), bad, jobs_pb2.ResultAck)
    assert e.value.field == "episode.uncorrected_steps"
    # That was a failed attempt: the job went back to the queue. The holder's error fails an
    # attempt too, never the run.
    lease = ask(
        keys.job_lease("sec9", "mallory"),
        jobs_pb2.LeaseRequest(worker_id="mallory"),
        jobs_pb2.LeaseReply,
    ).lease
    assert lease.job.job_id == job.job_id
    err = jobs_pb2.JobResult(
        lease_id=lease.lease_id, job_id=job.job_id, worker_id="mallory", error="boom"
    )
    assert ask(keys.job_result("sec9", "mallory"), err, jobs_pb2.ResultAck).accepted
    system.worker("honest", "sec9")
    assert system.wait("orchestrator", 240) == 0, system.log("orchestrator")
    summary = json.loads((out / "summary.json").read_text())
    rows = read_rows(out)
    assert sorted(r["job_id"] for r in rows) == sorted([job.job_id, *others])
    assert {r["worker"] for r in rows} == {"honest"}
    assert summary["run"]["refused_messages"] >= 3
    assert summary["failed_jobs"] == []


# The sealed file's framing (ikq_common::sealed): a 16-byte header, then per record a u32 length,
# an 8-byte head, the payload and a 32-byte tag.
SEALED_HEADER, SEALED_PREFIX, SEALED_TAG = 16, 12, 32


def journal_records(path) -> list[tuple[int, int]]:
    """(offset, payload length) of each complete record in a sealed journal file."""
    data = path.read_bytes() if path.exists() else b""
    out, at = [], SEALED_HEADER
    while at + SEALED_PREFIX <= len(data):
        length = int.from_bytes(data[at : at + 4], "little")
        end = at + SEALED_PREFIX + length + SEALED_TAG
        if end > len(data):
            break
        out.append((at, length))
        at = end
    return out


def test_rel1_a_killed_orchestrator_resumes_its_run_with_nothing_lost(system, tmp_path):
    """Results lived in memory only: kill -9 lost everything counted so far and the output
    directory then refused reuse."""
    exp, out = baseline_run(system, tmp_path, "rel1", episodes=4)
    system.worker("w1", "rel1")
    system.worker("w2", "rel1")
    journal = out / "journal.binpb"
    t0 = time.monotonic()
    while len(journal_records(journal)) < 2:
        assert time.monotonic() - t0 < 180, system.log("orchestrator")
        time.sleep(0.1)
    system.kill("orchestrator")  # SIGKILL
    before = len(journal_records(journal))
    assert not (out / "summary.json").exists()
    system.start(
        "orchestrator",
        [str(BIN_DIR / "ikq-orchestrator"), "serve", "--resume", str(out), "--no-progress"],
        "orchestrator",
    )
    assert system.wait("orchestrator", 240) == 0, system.log("orchestrator")
    rows = read_rows(out)
    assert len(rows) == 4 and len({r["job_id"] for r in rows}) == 4
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["counted"] == 4
    assert len(journal_records(journal)) >= 4 and before >= 2
    assert "resuming run rel1" in system.log("orchestrator")
    # A journal changed after the fact refuses the resume, naming the file and the offset: a
    # flipped bit in a length or a value, a record deleted, a special file in its place.
    good = journal.read_bytes()
    (a, _), (b, length), *_ = journal_records(journal)
    value = b + SEALED_PREFIX + length // 2
    second = good[b : b + SEALED_PREFIX + length + SEALED_TAG]

    def resume():
        return subprocess.run(
            [str(BIN_DIR / "ikq-orchestrator"), "serve", "--resume", str(out), "--no-progress"],
            capture_output=True,
            text=True,
            timeout=30,
            env=dict(os.environ),
        )

    for bad in [
        good[:b] + bytes([good[b] ^ 0x80]) + good[b + 1 :],
        good[:value] + bytes([good[value] ^ 0x10]) + good[value + 1 :],
        good[:a] + good[b:],
        good + second,
    ]:
        journal.write_bytes(bad)
        refused = resume()
        assert refused.returncode != 0, refused.stderr
        assert f"corrupt file {journal}" in refused.stderr and "at byte" in refused.stderr
        assert journal.read_bytes() == bad, "a refused journal is left as found"
    journal.unlink()
    journal.symlink_to("/dev/zero")
    refused = resume()
    assert refused.returncode != 0 and "not a regular file" in refused.stderr, refused.stderr
    # A fresh run into the same directory is refused; --resume of a finished run is a no-op.
    again = subprocess.run(
        [str(BIN_DIR / "ikq-orchestrator"), "serve", "--experiment", str(exp), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=30,
        env=dict(os.environ),
    )
    assert again.returncode != 0 and "--resume" in again.stderr


def test_rel3_a_full_disk_acknowledges_nothing_unjournaled_and_the_run_completes(system, tmp_path):
    """The orchestrator's disk fills while it journals: each result it cannot record is
    refused with the reason (the worker keeps it and retries), no record is left half written
    in the journal, and once there is space again the run completes with every job counted
    once and a journal that reads back whole."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mount = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=512k", "tmpfs", str(disk)])
    if mount.returncode != 0:
        pytest.skip("mounting a tmpfs needs root")
    try:
        exp = write_experiment(
            tmp_path / "e.toml",
            name="rel3",
            episodes=10,
            modes=["baseline"],
            scenarios=["far-away"],
        )
        system.registry()
        system.corrector()
        out = disk / "out"
        system.orchestrator(exp, "rel3", out)
        journal = out / "journal.binpb"
        t0 = time.monotonic()
        while not journal.exists():
            assert time.monotonic() - t0 < 30, system.log("orchestrator")
            time.sleep(0.05)
        # Fill the disk: the journal's first page takes a few records, then nothing fits.
        filler = disk / "filler"
        with filler.open("wb", buffering=0) as f:
            try:
                while True:
                    f.write(b"\0" * 4096)
            except OSError:
                pass
        system.worker("w1", "rel3")
        t0 = time.monotonic()
        while "cannot write the journal" not in system.log("orchestrator"):
            assert time.monotonic() - t0 < 180, system.log("orchestrator")
            time.sleep(0.1)
        full_at = len(journal_records(journal))
        records_end = max(
            (at + SEALED_PREFIX + n + SEALED_TAG for at, n in journal_records(journal)),
            default=SEALED_HEADER,
        )
        assert journal.stat().st_size == records_end, "a refused append left bytes behind"
        assert "No space left on device" in system.log("orchestrator")
        filler.unlink()  # space is back: the worker's retry is counted
        assert system.wait("orchestrator", 240) == 0, system.log("orchestrator")
        rows = read_rows(out)
        assert len(rows) == 10 and len({r["job_id"] for r in rows}) == 10
        counted = json.loads((out / "summary.json").read_text())["run"]["counted"]
        assert counted == 10 and 0 < full_at < 10
        resumed = subprocess.run(
            [str(BIN_DIR / "ikq-orchestrator"), "serve", "--resume", str(out), "--no-progress"],
            capture_output=True,
            text=True,
            timeout=60,
            env=dict(os.environ),
        )
        assert resumed.returncode == 0, resumed.stderr
        assert "10 of 10 jobs already have their result" in resumed.stderr
        print(f"REL-3: the disk filled after {full_at} of 10 results; all 10 counted once")
    finally:
        if "orchestrator" in system.procs:
            system.kill("orchestrator")
        subprocess.run(["umount", "-l", str(disk)], check=False)


def run_soak(script: str, out, timeout_s: float = 600, **settings) -> subprocess.CompletedProcess:
    """Run a soak script of scripts/ with this suite's binaries, into `out`."""
    from conftest import REPO

    env = dict(os.environ, IKQ_BIN_DIR=str(BIN_DIR), OUT=str(out), **settings)
    return subprocess.run(
        ["bash", str(REPO / "scripts" / script)],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


def soak(script: str, out, **settings) -> dict:
    """Run a soak script of scripts/ short, into `out`; its summary.json."""
    proc = run_soak(script, out, **settings)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads((out / "summary.json").read_text())


def test_rel5_a_short_soak_counts_every_answered_result_once_and_keeps_its_files(tmp_path):
    """The soak script, short (scripts/soak.sh; the long run is results/soak): simulated workers
    leasing and reporting back to back; every cycle the load generator saw answered is in the
    journal exactly once, none failed, and the orchestrator's open files stay flat."""
    s = soak("soak.sh", tmp_path / "soak", SOAK_S="8", SAMPLE_S="2", EPISODES="50000")
    assert s["lease_and_result_cycles_answered"] > 0 and s["cycles_failed"] == 0, s
    assert s["journaled_results"] == s["lease_and_result_cycles_answered"], s
    lo, hi = s["open_files_min_max"]
    assert hi - lo <= 3, s
    print(f"REL-5 (short): {s['journaled_results']} results, {s['cycles_per_s']:.0f} cycles/s")


def test_rel5_a_short_soak_with_real_episodes_counts_each_once(tmp_path):
    """The real-episode soak script, short (scripts/soak_episodes.sh; the long run is
    results/soak-episodes): Table I's six cells at one episode each through `ikq-orchestrator
    run`, every episode counted once, none colliding corrected, each process sampled."""
    settings = {"EPISODES": "1", "SAMPLE_S": "1", "MAX_RSS_GROWTH": "none"}
    s = soak("soak_episodes.sh", tmp_path / "soak", **settings)
    assert s["counted"] == s["episodes"] == 6 and s["duplicate_results"] == 0, s
    assert s["corrected_collisions"] == 0 and s["uncorrected_steps"] == 0, s
    names = {p.split()[0] for p in s["processes"]}
    assert {"ikq-orchestrator", "ikq-registry", "ikq-corrector", "worker"} <= names, names
    # six episodes do not settle: the growth is measured, not held to the long run's bound
    assert s["rss_growth_allowed"] is None, s
    assert isinstance(s["rss_growth_after_a_quarter_max"], float), s


def test_rel5_the_real_episode_soak_refuses_a_bound_on_memory_growth_it_cannot_use(tmp_path):
    """MAX_RSS_GROWTH is checked before anything runs, and the refusal names it."""
    for bad in ("ten", "nan", "-0.1", "11"):
        proc = run_soak("soak_episodes.sh", tmp_path, timeout_s=30, MAX_RSS_GROWTH=bad)
        assert proc.returncode == 2 and "MAX_RSS_GROWTH" in proc.stderr, (bad, proc.stderr)
        assert not (tmp_path / "samples.csv").exists()


def test_the_limits_document_matches_the_corrector():
    """docs/limits.md's parameter table is what `ikq-corrector params` says."""
    from conftest import REPO

    doc = json.loads(
        subprocess.run(
            [str(BIN_DIR / "ikq-corrector"), "params"], capture_output=True, text=True, check=True
        ).stdout
    )
    table = {}
    for line in (REPO / "docs" / "limits.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[0].startswith("`") and cells[2][:1] in "([":
            table[cells[0].split("`")[1]] = cells
    numbers = [f for f in doc["ranges"] if f["range"] is not None]
    for f in numbers:
        _, default, rng, unit = table[f["name"]]
        r = f["range"]
        lo = "(" if r["min_open"] else "["
        assert rng == f"{lo}{r['min']:g}, {r['max']:g}]", f
        assert unit == f["unit"], f
        if f["name"] != "qd1_rad_s":
            assert float(default) == doc["defaults"][f["name"]], f
    assert set(table) == {f["name"] for f in numbers}
