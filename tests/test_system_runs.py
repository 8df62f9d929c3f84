"""Whole runs across real processes: every cell, every episode exactly once, through worker
crashes and corrector restarts, with obstacles that appear mid-episode."""

from __future__ import annotations

import csv
import os
import subprocess
import time

from conftest import FIXTURES, REPO, Traces, orchestrator_run, write_experiment
from ikq_sim import summary as run_summary
from ikq_sim.proto import trace_pb2

CORRECTED_SOURCES = {trace_pb2.ACTION_SOURCE_CORRECTED, trace_pb2.ACTION_SOURCE_HOLD}


def read_summary(out):
    summary = run_summary.load(out)  # checked against ikq.v1.RunSummary (report.proto)
    with (out / "episodes.csv").open() as f:
        rows = list(csv.DictReader(f))
    return summary, rows


def start_run(system, tmp_path, run: str, worker: str, **experiment):
    """Registry, corrector, `ikq-orchestrator serve` for an experiment, and one worker; returns
    the trace collector and the output directory."""
    exp = write_experiment(tmp_path / "exp.toml", name=run, **experiment)
    traces = Traces(system.session)
    system.registry()
    system.corrector()
    out = tmp_path / "out"
    system.orchestrator(exp, run, out)
    system.worker(worker, run)
    return traces, out


def test_run_with_two_workers_counts_every_cell_exactly_once(tmp_path):
    exp = write_experiment(
        tmp_path / "exp.toml",
        name="e2e",
        episodes=2,
        seed=5,
        modes=["baseline", "ikinqp-rl"],
        scenarios=["far-away", str(FIXTURES / "appear-mid-episode.toml")],
        n_points=7,
    )
    out = tmp_path / "out"
    proc = orchestrator_run(exp, out, workers=2)
    assert proc.returncode == 0, proc.stderr[-3000:]
    # the run's scene key and registry state never sit in the results, and go with the run
    assert not any(out.rglob("scene.key")) and not any(out.rglob("registry.state"))
    assert (tmp_path / "state" / "runs").is_dir()
    assert not any((tmp_path / "state" / "runs").iterdir())
    summary, rows = read_summary(out)
    cells = {(c["scenario"], c["mode"]): c for c in summary["cells"]}
    assert set(cells) == {
        (s, m) for s in ("far-away", "appear-mid-episode") for m in ("baseline", "ikinqp-rl")
    }
    assert all(c["episodes"] == 2 for c in cells.values())
    assert len(rows) == 8 and len({r["job_id"] for r in rows}) == 8
    assert {int(r["seed"]) for r in rows} == {5, 6}
    assert summary["run"]["counted"] == 8
    for (_, mode), c in cells.items():
        if mode == "ikinqp-rl":
            assert c["n_points"] == 7
            assert c["collisions"] == 0
            assert c["uncorrected_steps"] == 0
            assert c["corrector_calls"] > 0 and c["corrector_p50_ms"] > 0
        else:
            assert c["n_points"] is None and c["uncorrected_steps"] > 0
    table = (out / "table.md").read_text()
    assert "| far-away | 7 |" in table and "| appear-mid-episode | 7 |" in table
    assert {r["worker"] for r in rows} <= {
        f"{summary['run']['run']}-w1",
        f"{summary['run']['run']}-w2",
    }
    assert "finished" in (out / "logs" / "worker-1.log").read_text()
    # Provenance: the build, the experiment as run, and what each counted worker runs.
    assert summary["schema_version"] == 3
    prov = summary["provenance"]
    assert len(prov["orchestrator"]["git_revision"]) == 40
    assert prov["experiment_toml"] == exp.read_text()
    assert prov["started_at"] <= prov["ended_at"]
    assert set(prov["workers"]) == {r["worker"] for r in rows}
    software = [w["versions"] for w in prov["workers"].values()]
    assert all(w["mujoco"] and len(w["policy_sha256"]) == 64 for w in software)


def compare_runs():
    """scripts/compare_runs.py, the comparison a reviewer runs on two runs of one experiment."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "compare_runs.py"
    spec = importlib.util.spec_from_file_location("compare_runs", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_episodes_are_bit_identical_whichever_worker_ran_them_in_whatever_order(tmp_path):
    """An episode is a function of (scenario, mode, n, seed, parameters, code) alone: the same
    jobs with 1 worker (one env instance runs them all, one after another) and with 2 (other
    instances, other orders) give the same episodes.csv, field for field, but the wall clock."""
    results = {}
    for workers in (1, 2):
        exp = write_experiment(
            tmp_path / f"exp{workers}.toml",
            name="det",
            episodes=2,
            seed=5,
            modes=["baseline", "ikinqp-rl"],
            scenarios=["far-away", str(FIXTURES / "appear-mid-episode.toml")],
            n_points=7,
            # A hold on a rejected reply is part of the episode; a hold on a reply that came
            # late is the machine's: give the debug build on 2 busy cores time to answer.
            corrector_timeout_s=2.0,
        )
        out = tmp_path / f"out{workers}"
        proc = orchestrator_run(exp, out, workers=workers)
        assert proc.returncode == 0, proc.stderr[-3000:]
        results[workers] = out
    compare = compare_runs()
    one, two = compare.episodes(results[1]), compare.episodes(results[2])
    assert len(one) == 8
    assert compare.differences(one, two) == []
    assert compare.main([str(results[1]), str(results[2])]) == 0


def test_the_same_run_through_a_router(tmp_path):
    """The orchestrator as the Zenoh router, every other process a client of it: the wiring a
    cluster uses with zenohd (deploy/zenoh/router.json5)."""
    from conftest import free_port

    exp = write_experiment(
        tmp_path / "exp.toml", name="router", episodes=1, scenarios=["far-away"], n_points=7
    )
    out = tmp_path / "out"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = orchestrator_run(exp, out, "--mode", "router", "--listen", endpoint, workers=1)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary, rows = read_summary(out)
    assert [c["episodes"] for c in summary["cells"]] == [1, 1] and len(rows) == 2


def test_slurm_array_tasks_serve_a_run_and_end_with_it(system, tmp_path):
    """deploy/slurm/ikq-workers.sbatch as two array tasks (run by bash with Slurm's variables,
    no Slurm here) beside a registry, a corrector and `ikq-orchestrator serve`: every episode
    counted once, each by one of the tasks, and both tasks exit 0 when the run has finished."""
    exp = write_experiment(
        tmp_path / "exp.toml",
        name="slurm",
        episodes=2,
        modes=["baseline", "ikinqp-rl"],
        scenarios=["far-away"],
        n_points=7,
    )
    system.registry()
    system.corrector()
    out = tmp_path / "out"
    system.orchestrator(exp, "slurm", out)
    tasks = []
    for task in (0, 1):
        env = dict(
            os.environ,
            IKQ_ROUTER=system.endpoint,
            IKQ_ZENOH_MODE="peer",  # the test's hub is a peer, a cluster's a router
            IKQ_REPO=str(REPO),
            IKQ_IDENTITY="hpc",
            IKQ_RUN="slurm",
            SLURM_ARRAY_JOB_ID="77",
            SLURM_ARRAY_TASK_ID=str(task),
        )
        log = (tmp_path / f"task{task}.log").open("wb")
        script = REPO / "deploy" / "slurm" / "ikq-workers.sbatch"
        tasks.append(
            subprocess.Popen(["bash", str(script)], env=env, stdout=log, stderr=subprocess.STDOUT)
        )
    assert system.wait("orchestrator", 300) == 0, system.log("orchestrator")
    for i, t in enumerate(tasks):
        assert t.wait(60) == 0, (tmp_path / f"task{i}.log").read_text()[-3000:]
    summary, rows = read_summary(out)
    assert [c["episodes"] for c in summary["cells"]] == [2, 2] and len(rows) == 4
    assert len({r["job_id"] for r in rows}) == 4
    assert all(r["worker"].startswith("hpc.") for r in rows), [r["worker"] for r in rows]


def test_a_killed_worker_loses_no_episode(system, tmp_path):
    traces, out = start_run(
        system,
        tmp_path,
        "kill",
        "doomed",
        episodes=3,
        modes=["baseline"],
        scenarios=["far-away"],
        lease_s=2,
    )
    traces.wait_for(lambda s: len(s) >= 20, 120, "the first worker to be mid-episode")
    system.kill("doomed")  # SIGKILL mid-episode: its lease must expire and the job run again
    system.worker("survivor", "kill")
    assert system.wait("orchestrator", 300) == 0, system.log("orchestrator")
    summary, rows = read_summary(out)
    assert summary["cells"][0]["episodes"] == 3
    assert sorted(int(r["episode"]) for r in rows) == [0, 1, 2]
    assert summary["run"]["expired_leases"] >= 1
    assert {r["worker"] for r in rows} == {"survivor"}


def test_a_corrector_restart_loses_no_episode_and_executes_no_uncorrected_action(system, tmp_path):
    traces, out = start_run(
        system,
        tmp_path,
        "restart",
        "w",
        episodes=3,
        modes=["ikinqp-rl"],
        scenarios=["middle"],
        corrector_timeout_s=0.2,
    )
    traces.wait_for(lambda s: len(s) >= 15, 120, "corrected steps")
    system.kill("corrector")
    n_before = len(traces.snapshot())
    traces.wait_for(
        lambda s: any(x.source == trace_pb2.ACTION_SOURCE_HOLD for x in s[n_before:]),
        60,
        "the worker to hold while the corrector is down",
    )
    time.sleep(1.0)
    system.corrector()
    assert system.wait("orchestrator", 300) == 0, system.log("orchestrator")
    summary, rows = read_summary(out)
    cell = summary["cells"][0]
    assert cell["episodes"] == 3 and len(rows) == 3
    assert cell["uncorrected_steps"] == 0
    assert cell["held"] > 0
    samples = traces.snapshot()
    assert samples and all(s.source in CORRECTED_SOURCES for s in samples)


def handled(system, name: str) -> int:
    """Corrections a corrector reports it answered (its periodic latency log lines)."""
    import re

    log = (system.tmp / f"{name}.log").read_text(errors="replace")  # all of it
    return sum(int(n) for n in re.findall(r"corrector latency .*? requests=(\d+)", log))


def test_corrector_replicas_share_a_run_and_a_killed_one_costs_no_episode(system, tmp_path):
    exp = write_experiment(
        tmp_path / "exp.toml",
        name="replicas",
        episodes=4,
        modes=["ikinqp-rl"],
        scenarios=["middle"],
        corrector_timeout_s=0.2,
    )
    config = tmp_path / "corrector.toml"
    config.write_text("metrics_interval_s = 0.5\n")
    traces = Traces(system.session)
    system.registry()
    for name in ("corrector-a", "corrector-b"):
        system.corrector("--config", str(config), name=name)
    out = tmp_path / "out"
    system.orchestrator(exp, "replicas", out)
    system.worker("w", "replicas")
    traces.wait_for(lambda s: len(s) >= 80, 180, "corrected steps")
    time.sleep(1.0)  # a latency log line from each
    assert handled(system, "corrector-a") > 0 and handled(system, "corrector-b") > 0, system.log(
        "corrector-b"
    )
    system.kill("corrector-b")
    a_before = handled(system, "corrector-a")
    assert system.wait("orchestrator", 300) == 0, system.log("orchestrator")
    summary, rows = read_summary(out)
    cell = summary["cells"][0]
    assert cell["episodes"] == 4 and len(rows) == 4
    assert cell["collisions"] == 0 and cell["uncorrected_steps"] == 0, cell
    samples = traces.snapshot()
    assert samples and all(s.source in CORRECTED_SOURCES for s in samples)
    time.sleep(1.0)
    a_after = handled(system, "corrector-a")
    assert a_after > a_before  # the survivor took the rest
    # each correction was solved by one replica, not by both (zenoh alone asks every one)
    assert a_after + handled(system, "corrector-b") <= cell["corrector_calls"], cell


def test_an_obstacle_appearing_mid_episode_reaches_the_next_correction(system, tmp_path):
    traces, _ = start_run(
        system,
        tmp_path,
        "appear",
        "w",
        episodes=1,
        modes=["ikinqp-rl"],
        scenarios=[str(FIXTURES / "appear-mid-episode.toml")],
    )
    assert system.wait("orchestrator", 300) == 0, system.log("orchestrator")
    corrected = [s for s in traces.snapshot() if s.source == trace_pb2.ACTION_SOURCE_CORRECTED]
    assert corrected
    # A correction proposed at control step k drives steps k+1..: the block appears at step 30,
    # so every step driven by a correction asked at or after step 30 names a newer scene.
    before = {s.scene_version for s in corrected if s.step <= 30}
    after = [s for s in corrected if s.step > 38]
    assert len(before) == 1 and after
    assert all(s.scene_version > max(before) for s in after)


def test_leases_shorter_than_an_episode_are_kept_alive_by_renewals(tmp_path):
    """A worker renews its lease every third of lease_s while it runs the episode: with 1 s
    leases and episodes of several seconds, no lease expires and nothing runs twice. (Middle at
    n = 7 with a 400-step horizon: the corrected arm does not end at the goal there, so every
    episode runs its horizon; at n = 3 the shipped policy ends some in under a second.)"""
    import dataclasses

    from ikq_sim.env.scenario import dumps, load

    long_middle = tmp_path / "long-middle.toml"
    long_middle.write_text(dumps(dataclasses.replace(load("middle"), horizon_steps=400)))
    exp = write_experiment(
        tmp_path / "exp.toml",
        name="renew",
        episodes=4,
        lease_s=1,
        modes=["ikinqp-rl"],
        scenarios=[str(long_middle)],
        n_points=7,
    )
    out = tmp_path / "out"
    # two workers: an idle one would be handed the other's job if its lease expired
    proc = orchestrator_run(exp, out, workers=2)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary, rows = read_summary(out)
    assert all(float(r["wall_s"]) > 1.5 for r in rows), [r["wall_s"] for r in rows]
    assert summary["run"]["expired_leases"] == 0 and summary["run"]["duplicate_results"] == 0


def test_an_experiment_without_a_corrector_section_keeps_the_buffer_on_unseen_scenes(tmp_path):
    """Safe by default through the whole system (issue 13): an experiment file with no
    `[corrector]` section, on generated scenes of three kinds (a wall, several boxes, a late
    obstacle), n = 7, 9, 11: the workers run the robot's default configuration, nothing
    collides and MuJoCo's clearance never falls below the default buffer."""
    from ikq_sim.env.scenario import dumps
    from ikq_sim.env.scene_gen import generate

    scenes = []
    # late scene 1 drops its obstacle onto the shipped policy's peg (an episode no controller
    # can be blamed for); scene 3's appears outside the buffer (python-sim/tests/test_scene_gen.py)
    for kind, seed in (("wall", 1), ("boxes", 0), ("late", 3)):
        path = tmp_path / f"{kind}-{seed}.toml"
        path.write_text(dumps(generate(kind, seed)))
        scenes.append(str(path))
    exp = write_experiment(
        tmp_path / "exp.toml",
        name="unseen",
        episodes=1,
        seed=1000,
        modes=["ikinqp-rl"],
        scenarios=scenes,
        n_points=[7, 9, 11],
    )
    assert "[corrector]" not in exp.read_text()
    out = tmp_path / "out"
    proc = orchestrator_run(exp, out, workers=2)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary, rows = read_summary(out)
    assert len(summary["cells"]) == 9 and len(rows) == 9
    assert summary["corrector_params"]["buffer_m"] == 0.015  # the robot's default
    assert summary["corrector_params"]["tracking_model"] == "pd"
    for c in summary["cells"]:
        assert c["collisions"] == 0 and c["uncorrected_steps"] == 0, c
        assert c["min_distance_m"] >= 0.015, c


def test_a_broken_scenario_is_named_by_file_and_field_before_anything_starts(tmp_path):
    import subprocess

    from conftest import BIN_DIR, REPO

    text = (REPO / "scenarios" / "far-away.toml").read_text()
    bad = tmp_path / "mine.toml"
    bad.write_text(text.replace("horizon_steps = 200", "horizon_steps = 200\nbogus_key = 1"))
    exp = write_experiment(
        tmp_path / "exp.toml", name="bad", episodes=1, modes=["baseline"], scenarios=[str(bad)]
    )
    out = tmp_path / "out"
    t0 = time.monotonic()
    proc = orchestrator_run(exp, out, workers=1)
    assert proc.returncode != 0
    assert f"scenario {bad}: episode: unknown field(s) ['bogus_key']" in proc.stderr, proc.stderr
    assert time.monotonic() - t0 < 5.0
    assert not out.exists()  # nothing was started, no run directory made
    check = [str(BIN_DIR / "ikq-orchestrator"), "check", "--experiment"]
    proc = subprocess.run([*check, str(exp)], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode != 0 and "bogus_key" in proc.stderr
    # issue 34: what the corrector would refuse is refused before anything starts (a scene of
    # 1e9 m ran, every update refused and every correction held, and counted 0 % collisions)
    for old, new, field in (
        ("[-0.112, 0.139, 0.86]", "[1e9, 0.139, 0.86]", "obstacles[0].center_m[0]"),
        ("horizon_steps = 200", "horizon_steps = 1000000000000", "episode.horizon_steps"),
        (
            "[0.55, 0.3, 0.0, 1.8, 0.0, 1.042, -1.5707963]",
            "[0.0, 2.2, 0.0, 0.5, 0.0, 0.5, 0.0]",
            "initial.q_rad: the start is in collision",
        ),
    ):
        assert old in text, old
        bad.write_text(text.replace(old, new))
        proc = subprocess.run([*check, str(exp)], cwd=REPO, capture_output=True, text=True)
        assert proc.returncode != 0 and f"scenario {bad}: {field}" in proc.stderr, proc.stderr
    # Every shipped experiment, with examples/ on PYTHONPATH as goal-seeker.toml's header says
    # (its policy is examples/goal_seeker.py).
    examples = {**os.environ, "PYTHONPATH": str(REPO / "examples")}
    for shipped in sorted((REPO / "experiments").glob("*.toml")):
        proc = subprocess.run(
            [*check, str(shipped)], cwd=REPO, capture_output=True, text=True, env=examples
        )
        assert proc.returncode == 0, proc.stderr
        assert "is valid" in proc.stderr
    # the policy the workers would run: one that does not load, one that does not fit the task
    import numpy as np

    junk, small = tmp_path / "junk.npz", tmp_path / "small.npz"
    junk.write_text("not an npz")
    np.savez(small, n_layers=np.array(1), obs_dim=np.array(5), w0=np.zeros((8, 5)), b0=np.zeros(8))
    good = REPO / "experiments" / "table1.toml"
    for policy, says in ((junk, "cannot load it"), (small, "maps 5 observations to 8 actions")):
        proc = subprocess.run(
            [*check, str(good), "--policy", str(policy)], cwd=REPO, capture_output=True, text=True
        )
        assert proc.returncode != 0 and f"policy {policy}: {says}" in proc.stderr, proc.stderr
    proc = orchestrator_run(good, out, "--policy", str(small), workers=1)
    assert proc.returncode != 0 and "maps 5 observations" in proc.stderr
    assert not out.exists()


def test_a_people_scene_runs_in_all_three_modes(tmp_path):
    """The people experiment's shape across processes: a shielded episode asks the shield at
    every step, corrected ones keep out of the person, and the results say how fast the arm
    moved at any contact and when it first reached the goal."""
    exp = write_experiment(
        tmp_path / "exp.toml",
        name="people-e2e",
        episodes=1,
        seed=10000,
        modes=["baseline", "ikinqp-rl", "shield"],
        scenarios=["handover"],
        n_points=2,
    )
    out = tmp_path / "out"
    proc = orchestrator_run(exp, out, workers=2)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary, rows = read_summary(out)
    cells = {c["mode"]: c for c in summary["cells"]}
    assert set(cells) == {"baseline", "ikinqp-rl", "shield"}
    assert cells["baseline"]["collisions"] == cells["baseline"]["collisions_arm_moving"] == 1
    assert cells["ikinqp-rl"]["collisions"] == 0
    assert cells["shield"]["collisions_arm_moving"] == 0
    by_mode = {r["mode"]: r for r in rows}
    shield = by_mode["shield"]
    assert shield["corrector_calls"] == shield["steps"]
    assert int(shield["interventions"]) + int(shield["uncorrected_steps"]) == int(shield["steps"])
    assert float(by_mode["baseline"]["first_contact_arm_speed_rad_s"]) >= 0.05
    for r in rows:
        assert (r["time_to_goal_s"] != "") == (r["success_any_step"] == "true"), r
    assert "| handover | shield |" in (out / "table.md").read_text()


def test_a_taller_block_is_got_over_corrected_with_detours_and_not_without(tmp_path):
    """Issue 33 through the whole system: Middle with its block 1.4 times as tall, corrected
    (n = 2, tuning seed 10001), the robot's defaults (detours on): the arm gets over it to the
    goal, a detour counted in episodes.csv, nothing closer than the buffer. The mutation, the
    same run with `detour = "off"`: the corrector alone stops the arm at the block."""
    runs = {}
    for name, corrector in (("on", ""), ("off", '\n[corrector]\ndetour = "off"\n')):
        exp = write_experiment(
            tmp_path / f"{name}.toml",
            name=f"taller-{name}",
            episodes=1,
            seed=10001,
            modes=["ikinqp-rl"],
            scenarios=[str(FIXTURES / "middle-taller.toml")],
            n_points=2,
        )
        exp.write_text(exp.read_text() + corrector)
        out = tmp_path / name
        proc = orchestrator_run(exp, out, workers=1)
        assert proc.returncode == 0, proc.stderr[-3000:]
        _, (row,) = read_summary(out)
        runs[name] = row
    on, off = runs["on"], runs["off"]
    assert on["success"] == "true" and int(on["detours_started"]) >= 1, on
    assert int(on["detours_completed"]) >= 1 and int(on["detour_steps"]) > 0, on
    assert on["collided"] == "false" and float(on["min_distance_m"]) >= 0.015, on
    assert int(on["uncorrected_steps"]) == 0
    assert off["success"] == "false" and int(off["detours_started"]) == 0, off
    assert off["collided"] == "false"
