"""The paper's loop: the n-tables (Appendix D) under each reading, the tuning behind our
configuration, why the paper's configuration ends away from the goal, and the policies trained in
the loop."""

from __future__ import annotations

import csv
import json

from ikq_sim import paper
from ikq_sim.results.runs import SCENARIOS, Runs, cell, pct, rate, run_line
from ikq_sim.stats import rate_text


def sweep_shape(s: dict) -> list[str]:
    """The n-sweep's shape beside the paper's (Appendix D: success rising with n to 6-8,
    collisions at n = 9 and 11), from the cells."""
    cells = sorted(s["cells"], key=lambda c: c["n_points"])
    best = max(cells, key=lambda c: (c["success_rate"], -c["n_points"]))
    collided = [c["n_points"] for c in cells if c["collisions"]]
    ns = [n for n, (_, succ) in paper.N_SWEEP_20.items() if succ is not None]
    ours = ", ".join(
        f"{100 * c['success_rate']:.0f} % at n = {c['n_points']}"
        for c in cells
        if c["n_points"] in ns
    )
    theirs = ", ".join(f"{paper.N_SWEEP_20[n][1]} %" for n in ns)
    theirs_collided = ", ".join(
        f"{coll} % at n = {n}" for n, (coll, _) in sorted(paper.N_SWEEP_20.items()) if coll
    )
    rising = all(
        a["success_rate"] <= b["success_rate"]
        for a, b in zip(cells, cells[1:], strict=False)
        if b["n_points"] <= max(ns)
    )
    return [
        f"Against the paper's shape: success at the end is highest at n = {best['n_points']} "
        f"({100 * best['success_rate']:.0f} %) and "
        + ("rises" if rising else "does not rise")
        + f" with n up to {max(ns)} ({ours}; the paper: {theirs}); "
        + (
            f"collisions at n = {', '.join(map(str, collided))}"
            if collided
            else "no collision at any n"
        )
        + f" (the paper's: {theirs_collided}). Detours: "
        + s.get("corrector_params", {}).get("detour", "off")
        + ".",
        "",
    ]


def paper_n_columns(n: int, times: bool = False) -> str:
    """The paper's Appendix D cells for n (20 and 100 episodes), with their episode times."""
    p20, p100 = paper.N_SWEEP_20.get(n), paper.N_SWEEP_100.get(n)
    t20 = f" / {paper.N_SWEEP_20_TIME_S.get(n) or '—'}" if times else ""
    t100 = f" / {paper.N_SWEEP_100_TIME_S.get(n)}" if times else ""
    return (
        (f"{pct(p20[0])} / {pct(p20[1])}{t20}" if p20 else "—")
        + " | "
        + (f"{p100[0]} / {p100[1]} / {p100[2]:.4f}{t100}" if p100 else "—")
        + " |"
    )


def sweep(s: dict) -> list[str]:
    lines = [
        "| n | collision % [95 % CI] | success % at the end [95 % CI] | at any step | ended at "
        "the goal | closest (m) | mean episode (s, wall) | paper 20 eps: "
        "collision % / success % | paper 100 eps: collision % / success % / closest (m) |",
        "|---:|---:|---:|---:|---:|---:|---:|---|---|",
    ]
    for c in sorted(s["cells"], key=lambda c: c["n_points"]):
        n = c["n_points"]
        lines.append(
            f"| {n} | {rate(c, 'collision_rate')} | {rate(c, 'success_rate')} | "
            f"{rate(c, 'success_any_step_rate')} | {rate(c, 'goal_termination_rate')} | "
            f"{c['min_distance_m']:.4f} | {c['mean_episode_s']:.2f} | " + paper_n_columns(n)
        )
    return lines


def paper_reading(runs: Runs) -> list[str]:
    """Issue 38: the paper's Appendix D n-table (Middle, 20 episodes per n, tuning seeds) under
    each reading of Algorithm 1's line 8 that has a committed run, beside the paper's."""
    readings = [
        (r, runs.load(f"tuning-paper-reading-{r}"))
        for r in ("setpoint", "unscaled")
        if (runs.dir / f"tuning-paper-reading-{r}" / "summary.json").is_file()
    ]
    if not readings:
        return []
    out = [
        "## The paper's loop read two ways: Appendix D's n-table (Middle, tuning seeds)",
        "",
        'Issue 38. `execution = "setpoint"` commands each corrected point\'s set-point (the arm '
        'moves as planned); `"paper-unscaled"` reads Algorithm 1\'s line 8 literally (the '
        "action is q_c[i] − q_measured in radians, which the controller scales by 0.05, so the "
        "arm lags its plan; each lagging step is checked before it is commanded, "
        "docs/corrector.md). Middle at robosuite's 1000-step horizon "
        "(`experiments/scenarios/middle-50s.toml`), the paper's configuration, no detours, "
        "tuning seeds 10000–10019. A timeout is an episode that did not end at the goal "
        "(the reward's termination) within the horizon.",
        "",
        "| reading | n | collision % | success % at the end | ended at the goal % | "
        "timeouts | median time to goal (s) | closest (m) | paper 20 eps: collision % / "
        "success % / time (s) "
        "| paper 100 eps: collision % / success % / closest (m) / time (s) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|---|",
    ]
    for reading, s in readings:
        for c in sorted(s["cells"], key=lambda c: c["n_points"]):
            n, t = c["n_points"], c["median_time_to_goal_s"]
            out.append(
                f"| {reading} | {n} | {rate(c, 'collision_rate')} | {rate(c, 'success_rate')} | "
                f"{rate(c, 'goal_termination_rate')} | "
                f"{c['episodes'] - c['goal_terminations']} of {c['episodes']} | "
                f"{'—' if t is None else f'{t:.1f}'} | {c['min_distance_m']:.4f} | "
                + paper_n_columns(n, times=True)
            )
    out += ["", *paper_reading_verdict(readings)]
    for reading, s in readings:
        out += ["", run_line(runs, s, f"experiments/tuning-paper-reading-{reading}.toml")]
    return [*out, ""]


def paper_literal(runs: Runs) -> list[str]:
    """Issue 38: the literal reading with its lagging motion unchecked, as the paper ran it
    (`scripts/paper_literal.py`), beside the checked one: what the paper saw, and what our check
    of each lagging step does to it."""
    if not runs.has("tuning-paper-literal") or not runs.has("tuning-paper-reading-unscaled"):
        return []
    s = runs.load("tuning-paper-literal")
    checked = runs.load("tuning-paper-reading-unscaled")
    buffer_m = checked["corrector_params"]["buffer_m"]
    out = [
        "### The literal reading with the lagging motion unchecked, as the paper ran it",
        "",
        "The same loop as `unscaled` above with its check of each lagging step taken out (and "
        "so no off-plan stop): the certificate covers the plan only, as in the paper. A study "
        "(`ikq_sim.studies.paper_literal`), not a mode the product has.",
        "",
        "| n | collision % | success % at the end | timeouts | closest (m) | below the "
        f"{buffer_m} m buffer | checked (`unscaled` above): closest (m) | paper 20 eps: "
        "collision % / success % |",
        "|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for c in s["cells"]:
        n = c["n_points"]
        below = sum(r["min_distance_m"] < buffer_m for r in c["episode_rows"])
        theirs = cell(checked, "middle-50s", "ikinqp-rl", n)
        p20 = paper.N_SWEEP_20.get(n)
        out.append(
            f"| {n} | {rate_text(c['collisions'])} | {rate_text(c['success'])} | "
            f"{c['timeouts']} of {c['episodes']} | {c['min_distance_m']:.5f} | {below} of "
            f"{c['episodes']} | {theirs['min_distance_m']:.5f} | "
            + (f"{pct(p20[0])} / {pct(p20[1])}" if p20 else "—")
            + " |"
        )
    lo, hi = s["seeds"]
    out += [
        "",
        f"`results/tuning-paper-literal`: `.venv/bin/python scripts/paper_literal.py`, "
        f"`{s['scenario']}` seeds {lo}–{hi - 1} (tuning seeds), {s['cells'][0]['episodes']} "
        f"episodes per n, the corrector settings of `{s['experiment']}`, episodes run locally "
        "(two processes).",
        "",
        *reading_refuted(runs, s),
    ]
    return out


def reading_refuted(runs: Runs, literal: dict) -> list[str]:
    """Whether any reading reaches the paper's success where its n-table has it (n = 5-8 on
    Middle), and collides where it collided (n = 9, 11): the verdict on issue 38's lead, each
    clause from the cells."""
    ns = [n for n, (_, succ) in paper.N_SWEEP_20.items() if succ]
    collided_at = [n for n, (coll, _) in paper.N_SWEEP_20.items() if coll]
    theirs = [paper.N_SWEEP_20[n][1] for n in ns]
    runs_of = {r: runs.load(f"tuning-paper-reading-{r}") for r in ("setpoint", "unscaled")}
    best = {
        r: max(100 * cell(s, "middle-50s", "ikinqp-rl", n)["success_rate"] for n in ns)
        for r, s in runs_of.items()
    }
    best["literal, unchecked"] = max(
        100 * c["success"]["rate"] for c in literal["cells"] if c["n_points"] in ns
    )
    said = ", ".join(f"{b:.0f} % ({r})" for r, b in best.items())
    if any(b >= min(theirs) for b in best.values()):
        return [f"At n = {ns[0]}–{ns[-1]} the paper has {min(theirs)}–{max(theirs)} %; {said}.", ""]
    collisions = sum(
        c["collisions"]
        for s in runs_of.values()
        for c in s["cells"]
        if c["n_points"] in collided_at
    ) + sum(c["collisions"]["count"] for c in literal["cells"] if c["n_points"] in collided_at)
    lagging = [runs_of["unscaled"]["cells"], literal["cells"]]
    timed_out = all(
        c.get("timeouts", c["episodes"] - c.get("goal_terminations", 0)) == c["episodes"]
        for cells in lagging
        for c in cells
    )
    buffer_m = runs_of["unscaled"]["corrector_params"]["buffer_m"]
    below = [
        c["n_points"]
        for c in literal["cells"]
        if any(r["min_distance_m"] < buffer_m for r in c["episode_rows"])
    ]
    checked_below = [
        c["n_points"] for c in runs_of["unscaled"]["cells"] if c["min_distance_m"] < buffer_m
    ]
    clauses = [
        f"**The lead is refuted on Middle.** At n = {ns[0]}–{ns[-1]} the paper's loop succeeded "
        f"in {min(theirs)}–{max(theirs)} % of its episodes; the best of any reading here is "
        f"{said}."
    ]
    if timed_out:
        clauses.append(
            "Under the literal reading the arm never ends at the goal within the horizon, "
            "checked or not: the lag this reading implies does not explain the paper's successes."
        )
    clauses.append(
        f"The paper collided at n = {' and '.join(map(str, collided_at))}; the readings here "
        f"collided {collisions} times there."
    )
    if below and not checked_below:
        clauses.append(
            "The safety side shows all the same: unchecked, the lagging motion came closer than "
            f"the buffer (n = {', '.join(map(str, below))}, the table above), which the check "
            "of each lagging step prevents at every n."
        )
    clauses.append(
        'Table I\'s paper row keeps `execution = "setpoint"` (the arm moves as each corrected '
        "point says)."
    )
    return [" ".join(clauses), ""]


def paper_reading_verdict(readings: list[tuple[str, dict]]) -> list[str]:
    """What the readings' n-tables say against the paper's shape (success rising to n = 6-8,
    collisions at n >= 9), from the cells."""
    lines = []
    for reading, s in readings:
        cells = sorted(s["cells"], key=lambda c: c["n_points"])
        success = ", ".join(f"{100 * c['success_rate']:.0f}" for c in cells)
        collisions = sum(c["collisions"] for c in cells)
        ns = f"n = {cells[0]['n_points']}–{cells[-1]['n_points']}"
        lines.append(
            f"- `{reading}`: success at the end {success} % at {ns}; {collisions} collisions."
        )
    theirs = ", ".join(
        f"n = {n}: {'—' if succ is None else f'{succ} %'} success, {coll} % collisions"
        for n, (coll, succ) in sorted(paper.N_SWEEP_20.items())
    )
    return [f"Against the paper's 20-episode n-table ({theirs}):", "", *lines]


# A clip other than the paper's 0.2 is chosen only if it has more than this many more successes
# at the end over the three tuning cells (90 episodes): smaller differences are noise.
CLIP_MARGIN = 3


def tuning_choice(rows) -> tuple[int, float, dict, dict]:
    """From the tuning rows (clip, n, summary): the n with the most successes at the paper's
    clip, then the clip at that n (the paper's unless another beats it by > CLIP_MARGIN)."""

    def successes(s, n):
        return sum(cell(s, sc, "ikinqp-rl", n)["successes"] for sc in SCENARIOS)

    by_n = {n: successes(s, n) for clip, n, s in rows if clip == 0.2}
    best_n = max(by_n, key=lambda k: (by_n[k], -k))
    by_clip = {clip: successes(s, n) for clip, n, s in rows if n == best_n}
    best_clip = max(by_clip, key=by_clip.get)
    if by_clip[best_clip] - by_clip[0.2] <= CLIP_MARGIN:
        best_clip = 0.2
    return best_n, best_clip, by_n, dict(sorted(by_clip.items()))


def tuning(runs: Runs) -> list[str]:
    """The tuning runs behind experiments/table1.toml's n (and its clip), on tuning seeds."""
    tuned = [runs.load("tuning-n")] + [
        runs.load(f.parent.name) for f in sorted(runs.dir.glob("tuning-clip-*/summary.json"))
    ]
    rows = []
    for s in tuned:
        clip = s["corrector_params"]["action_clip_rad"]
        for n in sorted({c["n_points"] for c in s["cells"]}):
            rows.append((clip, n, s))
    rows.sort(key=lambda r: (r[0] != 0.2, r[0], r[1]))
    head = ["clip (rad)", "n"] + [
        f"{sc}: success at the end % [95 % CI] / any step / ended at the goal" for sc in SCENARIOS
    ]
    out = [
        "## Tuning our configuration (tuning seeds, not evaluation)",
        "",
        "| " + " | ".join(head) + " |",
        "|---:|---:" + "|---:" * len(SCENARIOS) + "|",
    ]
    for clip, n, s in rows:
        row = [f"{clip:g}", str(n)]
        for sc in SCENARIOS:
            c = cell(s, sc, "ikinqp-rl", n)
            row.append(
                f"{rate(c, 'success_rate')} / {100 * c['success_any_step_rate']:.0f} / "
                f"{100 * c['goal_termination_rate']:.0f}"
            )
        out.append("| " + " | ".join(row) + " |")
    first = tuned[0]
    lo = first["seed"]
    n, clip, by_n, by_clip = tuning_choice(rows)
    episodes = first["episodes_per_cell"] * len(SCENARIOS)
    ours = runs.load("table1")
    ran = (
        {c["n_points"] for c in ours["cells"] if c["mode"] == "ikinqp-rl"},
        ours["corrector_params"]["action_clip_rad"],
    )
    assert ran == ({n}, clip), f"results/table1 ran {ran}, the tuning chose n = {n}, clip {clip}"
    out += [
        "",
        f"`bash scripts/tune.sh`: seeds {lo}–{lo + first['episodes_per_cell'] - 1} of each "
        f"condition, corrected only, {first['episodes_per_cell']} episodes per cell, no "
        "collisions in any ("
        + ", ".join(f"`{s['_dir']}`" for s in tuned)
        + "). Successes at the end over the three conditions, of "
        f"{episodes}: at the paper's clip by n "
        + ", ".join(f"{k}: {v}" for k, v in by_n.items())
        + f"; at n = {n} by clip "
        + ", ".join(f"{k:g}: {v}" for k, v in by_clip.items())
        + f". Chosen: n = {n} (the most), and clip {clip:g}: "
        + (
            "the paper's, which no other clip beats by more than "
            f"{CLIP_MARGIN} episodes (a difference that small is noise at 30 per cell)"
            if clip == 0.2
            else "more than the margin above the paper's 0.2"
        )
        + "; `experiments/table1.toml` runs it.",
        "",
    ]
    assert all(c["collisions"] == 0 for s in tuned for c in s["cells"]), "a tuning cell collided"
    return out


def causes(runs: Runs) -> list[str]:
    """scripts/causes.py: one change at a time against the paper's loop, no obstacle."""
    f = runs.dir / "causes" / "summary.json"
    s = json.loads(f.read_text())
    out = [
        "## Why the paper's configuration ends away from the goal",
        "",
        "| variant (against the paper's loop; no obstacle) | success at the end % [95 % CI] "
        "| at any step | ended at the goal | final peg-to-goal distance, median (mm) |",
        "|---|---:|---:|---:|---:|",
    ]
    for c in s["cells"]:
        out.append(
            f"| {c['variant']} | {rate_text(c['success'])} | {rate_text(c['success_any_step'])} "
            f"| {rate_text(c['goal_terminated'])} | {1e3 * c['final_distance_m_p50']:.1f} |"
        )
    lo, hi = s["seeds"]
    out += [
        "",
        f"`results/causes`: `.venv/bin/python scripts/causes.py`, `{s['scenario']}` seeds "
        f"{lo}–{hi - 1} (tuning seeds), {s['cells'][0]['episodes']} episodes per variant, "
        "episodes run locally (the policy, the simulator and the corrector's JSON interface: "
        "`ikq-corrector solve --lines` then, the same library in-process through the `ikinqp` "
        "module now).",
        "",
    ]
    return out


def paper_loop_policy(runs: Runs) -> list[str]:
    """scripts/train_paper_loop.sh: the shipped policy trained on in the paper's loop (n = 7)."""
    tuned = runs.load("tuning-paper-loop-policy")
    before = runs.load("tuning-paper-loop-shipped")
    shipped = {sc: cell(before, sc, "ikinqp-rl", 7) for sc in ("train", *SCENARIOS)}
    with (runs.dir / "tuning-paper-loop-policy" / "training_progress.csv").open() as f:
        rows = list(csv.DictReader(f))
    steps, wall = int(rows[-1]["steps"]) - 130000, float(rows[-1]["wall_s"])
    out = [
        "### A policy trained on in the paper's loop (tuning seeds)",
        "",
        "| scenario, paper's configuration (n = 7) | shipped: success at the end % [95 % CI] / "
        "any step | trained on in the loop: success at the end / any step | collisions "
        "(both) |",
        "|---|---:|---:|---:|",
    ]
    for sc, before in shipped.items():
        after = cell(tuned, sc, "ikinqp-rl", 7)
        hits = before["collisions"] + after["collisions"]
        b_any, a_any = (pct(100 * c["success_any_step_rate"]) for c in (before, after))
        out.append(
            f"| {sc} | {rate(before, 'success_rate')} / {b_any} | "
            f"{rate(after, 'success_rate')} / {a_any} | "
            f"{hits} of {before['episodes'] + after['episodes']} |"
        )
    out += [
        "",
        f"`bash scripts/train_paper_loop.sh`: the shipped checkpoint trained on for {steps} "
        f"learner steps ({wall:.0f} s here, beside other work) on `train`, every action through "
        "the paper's configuration (`ikq-train --corrected 7`), then run at n = 7 on seeds "
        "10000–10029, 30 episodes per cell, the shipped policy the same way in the same session "
        "(`results/tuning-paper-loop-policy`, `results/tuning-paper-loop-shipped`). It ends in "
        "the success window more often without a block (none of either at the reward "
        "termination) but loses Middle and Partial-Block: in the trace of Middle seed 10001 "
        "(`scripts/goal_trace.py --policy`) it drives the peg down beside the block, stays "
        "there 2.5 cm from it for some 40 steps and then drifts off; the shipped policy went "
        "round the block there. It is in no table.",
        "",
    ]
    return out


def finetune(runs: Runs) -> list[str]:
    """scripts/train_with_corrector.sh: fine-tuning on Middle, plainly and through the wrapper."""
    out = [
        "## Training with the corrector in the loop (Middle, tuning seeds)",
        "",
        "| fine-tuned on Middle | learner steps, wall (s) | alone: collision | corrected "
        "(n = 2): collision | success at the end | at any step |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for arm, label in (("plain", "plainly"), ("corrected", "through `SafetyWrapper` (n = 2)")):
        d = runs.dir / f"finetune-middle-{arm}"
        s = runs.load(f"finetune-middle-{arm}")
        with (d / "training_progress.csv").open() as f:
            rows = list(csv.DictReader(f))
        steps = int(rows[-1]["steps"]) - 130000
        base, corr = cell(s, "middle", "baseline"), cell(s, "middle", "ikinqp-rl", 2)
        out.append(
            f"| {label} | {steps}, {float(rows[-1]['wall_s']):.0f} | "
            f"{rate(base, 'collision_rate')} | {rate(corr, 'collision_rate')} | "
            f"{rate(corr, 'success_rate')} | {rate(corr, 'success_any_step_rate')} |"
        )
    out += [
        "",
        "`bash scripts/train_with_corrector.sh`: the shipped checkpoint (130 000 steps) trained "
        "on for 3000 learner steps on Middle, once plainly and once with every action corrected "
        "(`ikq-train --corrected 2`), then evaluated on seeds 10000–10029, 30 episodes per cell "
        "(`results/finetune-middle-*`; the runs were made with the same commands under "
        "`runs/ft-*`). One training seed each, so no spread between trainings is known. Middle's "
        "block is seen in training here, so neither policy enters Table I.",
        "",
    ]
    return out
