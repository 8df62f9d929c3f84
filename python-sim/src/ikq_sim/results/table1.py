"""Table I's sections: a run's table with its latency, detours and figures; the calibration of
the conditions; the Panda; the second policy."""

from __future__ import annotations

import csv
import json

from ikq_sim import paper
from ikq_sim.modes import Mode
from ikq_sim.results.runs import SCENARIOS, Runs, cell, rate, run_line
from ikq_sim.stats import percentile


def table1(s: dict, prefix: str = "") -> list[str]:
    """Table I of a run over the three conditions (`prefix` + their names: "panda-" for the
    Panda's; the paper's columns only for the paper's arm, the Kinova)."""
    with_paper = not prefix
    ns = sorted({c["n_points"] for c in s["cells"] if c["mode"] == "ikinqp-rl"})
    head = ["condition", "baseline collision % [95 % CI]" + (" (paper)" if with_paper else "")]
    head.append("baseline success % at the end")
    for n in ns:
        head += [
            f"corrected n={n}: collision %",
            "success % at the end",
            "at any step",
            "closest (m)",
        ]
    if with_paper:
        head += ["paper corrected: collision % / success % / closest (m)"]
    lines = ["| " + " | ".join(head) + " |", "|---" + "|---:" * (len(head) - 1) + "|"]
    for sc in SCENARIOS:
        b = cell(s, prefix + sc, "baseline")
        p = paper.TABLE1[sc]
        base = rate(b, "collision_rate") if b else "—"
        row = [prefix + sc, f"{base} ({p['baseline']})" if b and with_paper else base]
        row.append(rate(b, "success_rate") if b else "—")
        for n in ns:
            c = cell(s, prefix + sc, "ikinqp-rl", n)
            row += (
                [
                    rate(c, "collision_rate"),
                    rate(c, "success_rate"),
                    rate(c, "success_any_step_rate"),
                    f"{c['min_distance_m']:.4f}",
                ]
                if c
                else ["—"] * 4
            )
        if with_paper:
            row.append(f"{p['collision']} / {p['success']} / {p['closest_m']:.4f}")
        lines.append("| " + " | ".join(row) + " |")
    return lines


def latency(runs: Runs, s: dict) -> list[str]:
    corrected = [c for c in s["cells"] if c["mode"] == "ikinqp-rl"]
    p50 = [c["corrector_p50_ms"] for c in corrected]
    p99 = [c["corrector_p99_ms"] for c in corrected]
    wait = [100 * c["corrector_wait_share"] for c in corrected]
    return [
        f"Correction round trip (worker → corrector → worker over Zenoh, every call, per cell): "
        f"p50 {min(p50):.2f}–{max(p50):.2f} ms, p99 {min(p99):.2f}–{max(p99):.2f} ms, against "
        f"the paper's ≈ {1e3 * paper.CALL_S:.0f} ms per iKinQP call "
        f"({1e3 * paper.CALL_S / max(p50):.0f}× or more at the median). Share of corrected "
        f"episode time spent waiting for corrections: {min(wait):.1f}–{max(wait):.1f} %."
        + wall_per_sim_s(runs, s)
    ]


def wall_per_sim_s(runs: Runs, s: dict) -> str:
    """Wall-clock time per simulated second, corrected over the policy alone, per condition of
    the run (medians over its episodes, `episodes.csv`: `wall_s / sim_s`; both modes in the
    same run, so on the same machine and under the same load)."""
    per: dict[tuple[str, str], list[float]] = {}
    with (runs.repo / s["_dir"] / "episodes.csv").open() as f:
        for r in csv.DictReader(f):
            per.setdefault((r["scenario"], r["mode"]), []).append(
                float(r["wall_s"]) / float(r["sim_s"])
            )
    alone, corrected = Mode.BASELINE, Mode.CORRECTED
    ratios = [
        f"{sc} {percentile(per[sc, corrected], 50) / percentile(per[sc, alone], 50):.2f}×"
        for sc in dict.fromkeys(sc for sc, _ in per)
        if (sc, alone) in per and (sc, corrected) in per
    ]
    if not ratios:
        return ""
    return (
        " Wall-clock time per simulated second, corrected over the policy alone (medians per "
        "episode, both in this run: the corrector, the detours and the round trips included): "
        + ", ".join(ratios)
        + "."
    )


def detours(s: dict) -> list[str]:
    """How often a run's corrected cells took detours (docs/corrector.md, detours), and what a
    detour decision cost; nothing for a run made before detours were counted."""
    corrected = [c for c in s["cells"] if c["mode"] == "ikinqp-rl" and "detours_started" in c]
    if not corrected or s.get("corrector_params", {}).get("detour", "off") == "off":
        return []

    def one(c: dict) -> str:
        n = "" if c["n_points"] is None else f" (n = {c['n_points']})"
        return (
            f"{c['scenario']}{n}: {c['episodes_with_detour']} of {c['episodes']} episodes with "
            f"a detour, {c['detours_completed']} of {c['detours_started']} followed to the end"
        )

    per_cell = "; ".join(one(c) for c in corrected)
    p99 = [c["detour_decision_p99_ms"] for c in corrected if c["detour_decision_p99_ms"]]
    cost = (
        " A detour decision (at a stall: imagining the policy, and planning where its way is "
        "blocked; at a parked detour: imagining it again) took "
        + (
            f"{min(p99):.0f} ms at the 99th percentile"
            if round(min(p99)) == round(max(p99))
            else f"{min(p99):.0f}–{max(p99):.0f} ms at the 99th percentile per cell"
        )
        + "."
        if p99
        else ""
    )
    return [f'Detours (`detour = "imagined"`): {per_cell}.{cost}', ""]


def table1_section(runs: Runs, name: str, title: str, prefix: str = "") -> list[str]:
    """A Table I run (results/<name>, experiments/<name>.toml): table, run, latency, figures."""
    s = runs.load(name)
    return [
        f"## Table I, {title} (evaluation seeds 0–99)",
        "",
        *table1(s, prefix),
        "",
        run_line(runs, s, f"experiments/{name}.toml"),
        "",
        *latency(runs, s),
        "",
        *detours(s),
        f"![collision and success rates](../{s['_dir']}/rates.png)",
        f"![closest distance per episode](../{s['_dir']}/closest_distance.png)",
        "",
    ]


def calibration(runs: Runs) -> list[str]:
    f = runs.dir / "calibration" / "summary.json"
    if not f.is_file():
        return []
    s = json.loads(f.read_text())
    check = runs.dir / "calibration-baseline"
    real = runs.load("calibration-baseline") if (check / "summary.json").is_file() else None
    out = [
        "## The conditions, calibrated on the baseline",
        "",
        "| condition | paper's baseline collision % | block centre (m) | jitter (m) | "
        "on recorded paths % | baseline run % [95 % CI] |",
        "|---|---:|---|---|---:|---:|",
    ]
    for c in s["conditions"]:
        b = cell(real, c["scenario"], "baseline") if real else None
        out.append(
            f"| {c['scenario']} | {paper.TABLE1[c['scenario']]['baseline']} | {c['center_m']} | "
            f"±{c['xy_jitter_m'][0]}, ±{c['xy_jitter_m'][1]} | "
            f"{100 * c['collision_rate']:.0f} | {rate(b, 'collision_rate') if b else '—'} |"
        )
    lo, hi = s["seeds"]
    out += [
        "",
        f"`results/calibration`: `.venv/bin/python scripts/calibrate.py`, calibration seeds "
        f"{lo}–{hi - 1} (never used for evaluation), {s['wall_s'] / 60:.0f} min: the block slides "
        "along the table toward the target until the baseline's rate on the recorded "
        f"obstacle-free paths is the paper's ± {100 * s['tolerance'] / 2:.1f} points."
        + (
            " `results/calibration-baseline`: the same seeds run as episodes, "
            + run_line(runs, real, "experiments/calibration-baseline.toml").split(": ", 1)[1]
            if real
            else ""
        ),
        "",
    ]
    return out


def goal_seeker(runs: Runs) -> list[str]:
    """A second policy that knows nothing of obstacles on Middle (results/goal-seeker)."""
    s = runs.load("goal-seeker")
    lines = [
        "## A second policy: a scripted goal seeker (Middle, evaluation seeds 0–99)",
        "",
        "`examples/goal_seeker.py`: a task-space P-controller that steers the peg tip straight "
        'at the goal and knows nothing of obstacles (`policy = "goal_seeker:make"`, run with '
        "`PYTHONPATH=examples`). The corrector and the detours see it only through its actions.",
        "",
        "| mode | collision % [95 % CI] | success % at the end | at any step | closest (m) |",
        "|---|---:|---:|---:|---:|",
    ]
    for mode, label in (("baseline", "the policy alone"), ("ikinqp-rl", "iKinQP-RL")):
        c = cell(s, "middle", mode)
        lines.append(
            f"| {label} | {rate(c, 'collision_rate')} | {rate(c, 'success_rate')} | "
            f"{rate(c, 'success_any_step_rate')} | {c['min_distance_m']:.4f} |"
        )
    return [
        *lines,
        "",
        run_line(runs, s, "experiments/goal-seeker.toml"),
        "",
        *detours(s),
    ]


def panda_wrist_closest(runs: Runs) -> str:
    """How many corrected Panda episodes had the wrist pair (link5, link7) as their closest."""
    with (runs.dir / "table1-panda" / "episodes.csv").open() as f:
        pairs = [r["min_distance_pair"] for r in csv.DictReader(f) if r["mode"] == "ikinqp-rl"]
    wrist = sum("link5" in p and "link7" in p for p in pairs)
    return f"that pair was the closest in {wrist} of the {len(pairs)} corrected episodes"


def panda_headline(runs: Runs) -> list[str]:
    """The second arm's Table I, our configuration, in the README."""
    s = runs.load("table1-panda")
    (n,) = {c["n_points"] for c in s["cells"] if c["mode"] == "ikinqp-rl"}
    lines = [
        "The same conditions with the Franka Panda (its own policy and corrector model, "
        f"n = {n}, `results/table1-panda`; its closest distance is its own wrist's, link5 to "
        "link7, about 2 cm by construction):",
        "",
        "| condition | baseline collision | corrected collision | corrected success at the end "
        "| baseline success at the end | closest distance, corrected (m) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for sc in SCENARIOS:
        b, c = cell(s, "panda-" + sc, "baseline"), cell(s, "panda-" + sc, "ikinqp-rl")
        lines.append(
            f"| panda-{sc} | {rate(b, 'collision_rate')} | {c['collisions']} of "
            f"{c['episodes']} | {rate(c, 'success_rate')} | {rate(b, 'success_rate')} | "
            f"{c['min_distance_m']:.4f} |"
        )
    return [*lines, ""]
