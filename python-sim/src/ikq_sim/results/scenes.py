"""Scenes beyond Table I's: the unseen-scene sweeps and the people who move."""

from __future__ import annotations

from ikq_sim.results.runs import Runs, cell, rate, run_line


def sweep_successes(s: dict) -> int:
    return sum(c["successes"] for c in s["cells"].values())


def scene_sweep(
    runs: Runs,
    name: str = "scene-sweep",
    title: str = "Unseen scenes (the certificate in execution)",
) -> list[str]:
    """A run of scripts/scene_sweep.py (results/<name>): per scene kind, episodes, exclusions,
    collisions, success and the closest distance."""
    s = runs.sweep(name)
    if s is None:
        return []
    kinds: dict[str, dict] = {}
    for cell_name, c in s["cells"].items():
        k = kinds.setdefault(
            cell_name.split(" ")[0],
            {
                "episodes": 0,
                "excluded": 0,
                "collisions": 0,
                "below_buffer": 0,
                "successes": 0,
                "min_distance_m": float("inf"),
            },
        )
        for key in ("episodes", "excluded", "collisions", "below_buffer", "successes"):
            k[key] += c[key]
        k["min_distance_m"] = min(k["min_distance_m"], c["min_distance_m"])
    out = [
        f"## {title}",
        "",
        "| kind | episodes | excluded (start inside the buffer, or a late obstacle inside it or"
        " within a braking arm's reach) | collisions |"
        " below the buffer | success | closest (m) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for kind, k in kinds.items():
        out.append(
            f"| {kind} | {k['episodes']} | {k['excluded']} | {k['collisions']} | "
            f"{k['below_buffer']} | {k['successes']} | {k['min_distance_m']:.4f} |"
        )
    ns = sorted({int(cell_name.split("n=")[1]) for cell_name in s["cells"]})
    overrides = [a for a in s.get("args", "").split() if "=" in a and not a.startswith("--")]
    out += [
        "",
        f"`results/{name}`: "
        f"`.venv/bin/python scripts/scene_sweep.py {s.get('args', '')}`, {s['episodes']} "
        f"corrected episodes on seeded scenes of `ikq_sim.env.scene_gen`, n in {ns}, the robot's "
        f"default corrector configuration (buffer {s['buffer_m']} m, "
        f"{'overrides: ' + ', '.join(overrides) if overrides else 'no overrides'}), in "
        f"{s['wall_s'] / 60:.0f} min on 2 processes; {s['uncorrected_steps']} uncorrected steps. "
        "Collisions and closest distances count the episodes not excluded. Of the "
        f"{s['excluded']} excluded, {s.get('excluded_by_braking', 0)} are late obstacles that "
        "appeared outside the buffer but within the reach of a braking arm; "
        f"{s.get('excluded_collisions', 0)} of all excluded episodes collided.",
        "",
    ]
    for e in s.get("below_buffer_episodes", []):
        out += [
            f"**Below the buffer, not excluded:** {e['kind']}-{e['scene_seed']}, seed {e['seed']}, "
            f"n = {e['n']}: closest {e['min_distance_m']:.4f} m (`{e['min_distance_pair']}`), "
            f"{e['failsafe']} failsafe replies, {e['held']} holds; no collision. A failure of "
            "SAFE-13, see docs/safety.md.",
            "",
        ]
    return out


PEOPLE = ("reach-across", "handover", "moving-box")


PEOPLE_MODES = (("baseline", "the policy alone"), ("ikinqp-rl", "iKinQP-RL"), ("shield", "shield"))


def people_rows(s: dict) -> list[str]:
    """Every cell of the people experiment: collisions (and those with the arm moving at the
    first contact, which a shield's guarantee rules out), task success, the median time the
    goal was first reached, the closest distance."""
    lines = [
        "| scene | mode | collision | with the arm moving | success at the end "
        "| success at any step | median time to goal (s) | closest distance (m) |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for sc in PEOPLE:
        for mode, label in PEOPLE_MODES:
            c = cell(s, sc, mode)
            n = c["episodes"]
            moving = c["collisions_arm_moving"]
            lo, hi = c["collision_arm_moving_rate_ci95"]
            t = c["median_time_to_goal_s"]
            lines.append(
                f"| {sc} | {label} | {rate(c, 'collision_rate')} | "
                f"{100 * moving / n:.0f} [{100 * lo:.0f}–{100 * hi:.0f}] | "
                f"{rate(c, 'success_rate')} | {rate(c, 'success_any_step_rate')} | "
                f"{'—' if t is None else f'{t:.2f}'} | {c['min_distance_m']:.4f} |"
            )
    return lines


def people_headline(runs: Runs) -> list[str]:
    """Obstacles that move: the three scenes with people, three modes (README)."""
    s = runs.load("people")
    return [
        "With people in the workspace (a forearm and hand that sweep across the path, reach in "
        "over the target, or push a box into the path, at up to 0.44 m/s; evaluation seeds "
        "0–99, 100 episodes per cell, n = 2; `results/people`): the corrector plans against "
        "their measured velocities and yields to them; the shield (the SaRA idea, "
        "[docs/shield.md](docs/shield.md)) lets the policy act until it must brake.",
        "",
        *people_rows(s),
        "",
        people_verdict(s),
        "",
    ]


def people_verdict(s: dict) -> str:
    """What the people experiment shows against its goal (0 collisions in both safe modes,
    within the declared speed), from its cells."""
    moving = [
        f"{100 * c['collision_rate']:.0f} % of {sc}"
        for sc in PEOPLE
        if (c := cell(s, sc, "ikinqp-rl"))["collisions_arm_moving"]
    ]
    shield_rest = sum(cell(s, sc, "shield")["collisions"] for sc in PEOPLE)
    shield_moving = sum(cell(s, sc, "shield")["collisions_arm_moving"] for sc in PEOPLE)
    ours = (
        "Corrected, the arm met no one: no collision in any cell, moving or at rest"
        if not moving
        else (
            "Not yet the goal (no collision in either safe mode while the obstacles keep to their "
            "declared speed and acceleration): corrected, the arm still met the person, moving, in "
            + " and ".join(moving)
            + " episodes"
        )
    )

    def versus(sc: str) -> float:
        return cell(s, sc, "shield")["success_rate"] - cell(s, sc, "ikinqp-rl")["success_rate"]

    ahead = [sc for sc in PEOPLE if versus(sc) > 0]
    tied = [sc for sc in PEOPLE if versus(sc) == 0]
    unlike = (f" except in {', '.join(ahead)}" if ahead else "") + (
        f" (as often in {', '.join(tied)})" if tied else ""
    )
    return (
        f"{ours}; shielded, it never touched anything while moving ({shield_moving} such "
        f"collisions), but was run into at rest in {shield_rest} of "
        f"{sum(cell(s, sc, 'shield')['episodes'] for sc in PEOPLE)} episodes, and it finished "
        f"less often than corrected{unlike}."
    )


def people_section(runs: Runs) -> list[str]:
    s = runs.load("people")
    return [
        "## People in the workspace (evaluation seeds 0–99)",
        "",
        *people_rows(s),
        "",
        run_line(runs, s, "experiments/people.toml"),
        "",
        people_verdict(s),
        "",
        'Rates in % with Wilson 95 % intervals. "With the arm moving" counts the collisions '
        "whose first contact found the arm's fastest joint at 0.05 rad/s or more: the shield "
        "can only stop, so a person who walks on into the stopped arm still touches it (SaRA's "
        "guarantee is exactly that contacts happen at rest); the corrector also yields and "
        "retreats. Both safe modes plan each person under what its scene declares of it "
        "(SAFE-14): its `max_speed_m_s` (0.25–0.45 m/s) and, the corrector, twice its "
        "`max_accel_m_s2` (perception's velocity lags by half a step); until issue 34 both "
        "assumed 0.45 m/s and 5 m/s² of every obstacle, and the choices below were made under "
        "that (not tuned again since). How the scenes and the corrector's choices for moving "
        "obstacles were made: the scenes were laid out from the policy's path on `train` (seed "
        "0) and tried on seeds 0–3 (of the evaluation seeds, before the first run) and on "
        "tuning seeds 10000–10009; everything the corrector does with moving obstacles was "
        "chosen on tuning seeds: `retreat_step_rad = 0.4` and the failsafe's retreat from a "
        "moving obstacle on reach-across 10000–10059 (0.2, 0.4 and 0.8 on 10000–10019); giving "
        "way only to the obstacle that cut the plan, when it moves (`yield_min_speed_m_s = "
        "0.05`), backing away where holding is not certified longer, and `yield_below_steps = "
        "10` (of 4, 6, 8 and 10) on reach-across 10000–10059, handover 10000–10039 and moving-"
        "box 10000–10039. An earlier `yield_below_steps = 4` had been picked on seeds 0–3.",
        "",
    ]
