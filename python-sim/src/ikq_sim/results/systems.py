"""The system around the corrector: scaling with workers, capacity, beside mink."""

from __future__ import annotations

import json
import math

from ikq_sim.results.runs import Runs


def scaling(runs: Runs) -> list[str]:
    """The compose stack at 1, 2, 3 workers (`bash deploy/scale_bench.sh`)."""
    files = sorted(runs.dir.glob("compose-scale-*/summary.json"))
    if not files:
        return []
    rows = []
    for f in files:
        s = json.loads(f.read_text())
        rows.append((s["run"]["workers"], s["run"]["counted"], s["run"]["wall_s"]))
    rows.sort()
    base = rows[0][1] / rows[0][2]
    out = [
        "## Scaling with workers (compose, this 2-core machine)",
        "",
        "| workers | episodes | wall time (s) | episodes per minute | speed-up |",
        "|---:|---:|---:|---:|---:|",
    ]
    for w, n, wall in rows:
        out.append(f"| {w} | {n} | {wall:.1f} | {60 * n / wall:.1f} | {(n / wall) / base:.2f}× |")
    out += [
        "",
        "`bash deploy/scale_bench.sh`: `tests/fixtures/compose/small.toml` through the compose "
        "stack (router, registry, corrector, rerun bridge, orchestrator and k worker containers), "
        "copied to `results/compose-scale-<k>/`; wall time from the orchestrator's start to its "
        "last result.",
        "",
    ]
    return out


MINK_ROWS = (
    ("ours", "iKinQP (ours)"),
    ("mink", "mink 1.1.0 + DAQP"),
    ("mink_typed", "mink, its pairs' order repaired"),
)


def beside_mink(runs: Runs) -> list[str]:
    """The same contact-rich scenes through ours and mink (`bash scripts/bench_vs_mink.sh`)."""
    s = json.loads((runs.dir / "bench-vs-mink" / "summary.json").read_text())
    v = s["versions"]
    lines = [
        f"Beside mink on {s['scenes_n']} contact-rich scenes (a 10 cm cube 3 cm from the arm, the "
        "proposal pushing into it; one correction = 10 steps of 0.05 s; buffer "
        f"{s['buffer_m']} m; both called from Python, interleaved, in one run, each side's "
        "set-up for a scene outside its timer (ours: the cube as an `ikinqp.Scene`; mink: its "
        "limits); "
        f"`bash scripts/bench_vs_mink.sh`, {v['machine']}):",
        "",
        "| | per correction p50 / p99 (ms) | closest MuJoCo distance (m) | scenes inside the "
        "buffer | scenes penetrating |",
        "|---|---:|---:|---:|---:|",
    ]
    for key, label in MINK_ROWS:
        r = s[key]
        lines.append(
            f"| {label} | {r['p50_ms']:.3f} / {r['p99_ms']:.3f} | {r['min_distance_m']:.4f} | "
            f"{r['below_buffer']} | {r['penetrating']} |"
        )
    lines += [
        "",
        f"mink / ours, per scene: median {s['ratio_p50']:.1f}×, lowest {s['ratio_min']:.1f}× "
        "(the goal was 30×). Why mink goes in, and the repair: "
        "[docs/corrector.md](docs/corrector.md#beside-mink).",
        "",
    ]
    return lines


def capacity_rows(runs: Runs, replicas: int, prefix: str = "") -> tuple[dict, list[dict]]:
    doc = json.loads((runs.dir / "capacity" / f"{prefix}replicas-{replicas}.json").read_text())
    return doc, [dict(st["report"], saturated=st["saturated"]) for st in doc["steps"]]


def capacity_headline(runs: Runs) -> list[str]:
    """Simulated workers one corrector replica serves, and what 1000 workers need."""
    _, rows = capacity_rows(runs, 1)
    fine = [r for r in rows if not r["saturated"]]
    last, first_bad = fine[-1], next(r for r in rows if r["saturated"])
    per_worker = rows[0]["corrections_per_worker_per_s"]
    bad = first_bad["correction_refusals"] / (
        first_bad["correction_refusals"] + first_bad["corrections_per_s"] * first_bad["seconds"]
    )
    orch = json.loads((runs.dir / "capacity" / "orchestrator.json").read_text())
    best = max(orch["orchestrator_steps"], key=lambda r: r["corrections_per_s"])
    episodes_per_worker_s = per_worker / 100  # 100 corrections per 200-step episode at n = 2
    return [
        f"Capacity (`bash scripts/capacity.sh`, simulated workers asking what a simulating one "
        f"asks, {per_worker:.0f} corrections/s each): one corrector replica on this 2-core "
        f"machine served {last['workers']} workers ({last['corrections_per_s']:.0f} "
        f"corrections/s, p99 {last['correction_p99_ms']:.1f} ms); at {first_bad['workers']}, "
        f"{100 * bad:.1f} % were refused as busy. The first bottleneck of a 1000-worker run is "
        f"the corrector: about {1000 * per_worker:,.0f} corrections/s, "
        f"{math.ceil(1000 / last['workers'])} such replicas if they scale linearly (not "
        f"measured). The orchestrator handled up to {best['corrections_per_s']:.0f} lease-and-"
        f"result cycles/s, enough for about "
        f"{best['corrections_per_s'] / episodes_per_worker_s:,.0f} such workers. With every "
        f"process a client of one zenohd router (`ROUTER=1`), {router_summary(runs).rstrip('.')} "
        "([docs/results.md](docs/results.md#capacity-simulated-workers)).",
        "",
    ]


def router_summary(runs: Runs) -> str:
    """Where the router run saturated, beside the peer run, as a sentence."""
    _, peer = capacity_rows(runs, 1)
    _, routed = capacity_rows(runs, 1, "router-")

    def last_fine(rows):
        fine = [r for r in rows if not r["saturated"]]
        return fine[-1] if fine else None

    p, r = last_fine(peer), last_fine(routed)
    if r is None:
        return "it saturated at the first step."
    return (
        f"through the router one replica served {r['workers']} workers "
        f"({r['corrections_per_s']:.0f} corrections/s, p99 {r['correction_p99_ms']:.1f} ms) "
        f"where peer mode served {p['workers']} ({p['corrections_per_s']:.0f}/s, p99 "
        f"{p['correction_p99_ms']:.1f} ms)."
    )


def capacity(runs: Runs) -> list[str]:
    out = ["## Capacity (simulated workers)", ""]
    for prefix, replicas in (("", 1), ("", 2), ("router-", 1)):
        doc, rows = capacity_rows(runs, replicas, prefix)
        where = ", every process a client of one zenohd router" if prefix else ""
        out += [
            f"{replicas} corrector replica(s){where}, {doc['seconds_per_step']:.0f} s per step:",
            "",
            "| simulated workers | corrections/s | per worker | p50 / p99 (ms) | timeouts | "
            "refused as busy | scene updates/s | traces/s | saturated |",
            "|---:|---:|---:|---:|---:|---:|---:|---:|---|",
        ]
        for r in rows:
            out.append(
                f"| {r['workers']} | {r['corrections_per_s']:.0f} | "
                f"{r['corrections_per_worker_per_s']:.1f} | {r['correction_p50_ms']:.2f} / "
                f"{r['correction_p99_ms']:.2f} | {r['correction_timeouts']} | "
                f"{r['correction_refusals']} | {r['scene_updates_per_s']:.1f} | "
                f"{r['traces_per_s']:.0f} | {'yes' if r['saturated'] else 'no'} |"
            )
        out.append("")
    orch = json.loads((runs.dir / "capacity" / "orchestrator.json").read_text())
    out += [
        "The orchestrator (`ORCHESTRATOR=1 WORKERS=1,4,16,64 SECONDS_PER_STEP=3 bash "
        "scripts/capacity.sh`: a 60 000-episode "
        "experiment; simulated workers lease a job and report a minimal valid result back to "
        "back, every result journaled before it is acknowledged):",
        "",
        "| simulated workers | lease + result cycles/s | p50 / p99 (ms) | failed |",
        "|---:|---:|---:|---:|",
    ]
    for r in orch["orchestrator_steps"]:  # its "corrections" are lease-and-result cycles
        failed = r["correction_timeouts"] + r["correction_refusals"]
        out.append(
            f"| {r['workers']} | {r['corrections_per_s']:.0f} | {r['correction_p50_ms']:.2f} / "
            f"{r['correction_p99_ms']:.2f} | {failed} |"
        )
    out.append("")
    m = doc["mix"]
    out += [
        "`REPLICAS=1 bash scripts/capacity.sh` and `REPLICAS=2 ...` (`results/capacity/`): the "
        "registry and the correctors (release builds) on loopback, and `ikq-loadgen` stepping up "
        "simulated workers. Each one publishes its world at the start of every "
        f"{m['steps_per_episode']}-step episode, then, closed loop like the real worker, "
        f"waits {1e3 * m['sim_s_per_correction']:.0f} ms (the simulator's time for "
        f"{m['steps_per_correction']} executed points, measured), publishes "
        f"{m['steps_per_correction']} trace samples, and asks one alive corrector in turn for a "
        "correction of the start pose against the Middle block. Saturated: a worker gets under "
        "90 % of the rate one worker alone gets, or over 1 % of its corrections fail. The load "
        "generator shares the 2 cores with the services, so a replica's capacity on its own "
        "machine is higher. Two replicas on the same 2 cores add queue room (refusals are "
        "UNAVAILABLE: the solver queue was full), not CPU. 1000 workers with 2.2 s episodes "
        "ask the orchestrator for about 450 lease-and-result cycles per second. "
        "`ROUTER=1 bash scripts/capacity.sh`: the same with every process (registry, "
        "corrector, load generator) a client of one zenohd (the services' zenoh version) on "
        "loopback, so every correction, scene update and trace crosses the router, as it does "
        "across machines; "
        f"{router_summary(runs)}",
        "",
    ]
    return out
