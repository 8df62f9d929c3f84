"""`ikq-plot`: the paper's appendix figures from a run directory (as `ikq-orchestrator` writes
it): the closest distance to collision per episode for each condition, with the buffer line
(`closest_distance.png`), and collision and task-success rates per condition and mode
(`rates.png`). Both are written into the run directory. Given a training directory (as
`ikq-train --out` writes it, with `progress.csv`), it draws the learning curve instead
(`learning_curve.png`).

    ikq-plot runs/table1-100
    ikq-plot runs/train
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from ikq_sim.provenance import add_version_flag

BUFFER_M = 0.015


def label(mode: str, n: str | int | None) -> str:
    return mode if mode == "baseline" or n in (None, "") else f"{mode} n={n}"


def load(run: Path) -> tuple[list[dict], list[dict]]:
    summary = json.loads((run / "summary.json").read_text())
    with (run / "episodes.csv").open() as f:
        episodes = list(csv.DictReader(f))
    return summary["cells"], episodes


def plot(run: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells, episodes = load(run)
    scenarios = list(dict.fromkeys(c["scenario"] for c in cells))
    series = list(dict.fromkeys(label(c["mode"], c["n_points"]) for c in cells))
    colors = {s: plt.cm.tab10(i % 10) for i, s in enumerate(series)}

    fig, axes = plt.subplots(1, len(scenarios), figsize=(5 * len(scenarios), 4), squeeze=False)
    for ax, scenario in zip(axes[0], scenarios, strict=True):
        for s in series:
            rows = [
                e
                for e in episodes
                if e["scenario"] == scenario and label(e["mode"], e["n_points"]) == s
            ]
            rows.sort(key=lambda e: int(e["episode"]))
            if rows:
                ax.plot(
                    [int(e["episode"]) for e in rows],
                    [float(e["min_distance_m"]) for e in rows],
                    ".-",
                    ms=3,
                    lw=0.8,
                    color=colors[s],
                    label=s,
                )
        ax.axhline(BUFFER_M, color="tab:red", lw=1.2, ls="--", label="buffer 0.015 m")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_title(scenario)
        ax.set_xlabel("episode")
        ax.set_ylabel("closest distance to collision (m)")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"{run.name}: closest distance per episode (MuJoCo geometry)")
    fig.tight_layout()
    closest = run / "closest_distance.png"
    fig.savefig(closest, dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    width = 0.8 / max(len(series), 1)
    for ax, (key, title) in zip(
        axes, (("collision_rate", "collision %"), ("success_rate", "task success %")), strict=True
    ):
        for i, s in enumerate(series):
            values, low, high = [], [], []
            for scenario in scenarios:
                cell = next(
                    (
                        c
                        for c in cells
                        if c["scenario"] == scenario and label(c["mode"], c["n_points"]) == s
                    ),
                    None,
                )
                value = 100 * cell[key] if cell and cell[key] is not None else 0.0
                # runs made before the orchestrator wrote intervals have none: no error bar
                ci = [100 * x for x in (cell or {}).get(f"{key}_ci95", [value / 100] * 2)]
                values.append(value)
                # (Wilson's bound at 0 or n episodes can round to a hair inside the value)
                low.append(max(value - ci[0], 0.0))
                high.append(max(ci[1] - value, 0.0))
            xs = [j + (i - (len(series) - 1) / 2) * width for j in range(len(scenarios))]
            ax.bar(xs, values, width, color=colors[s], label=s)
            ax.errorbar(xs, values, yerr=[low, high], fmt="none", ecolor="k", lw=0.8, capsize=2)
        ax.set_xticks(range(len(scenarios)), scenarios)
        ax.set_ylim(0, 105)
        ax.set_title(title)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{run.name}: rates per condition and mode (bars: Wilson 95 % intervals)")
    fig.tight_layout()
    rates = run / "rates.png"
    fig.savefig(rates, dpi=110)
    plt.close(fig)
    return [closest, rates]


def learning_curve(train_dir: Path) -> Path:
    """Success, goal termination and return over the last 50 training episodes, per checkpoint."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with (train_dir / "progress.csv").open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError("progress.csv has no checkpoints yet")
    steps = [int(r["steps"]) for r in rows]
    fig, (rates, ret) = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    rates.plot(steps, [float(r["success_rate_50"]) for r in rows], "o-", label="task success")
    rates.plot(
        steps,
        [float(r["goal_termination_rate_50"]) for r in rows],
        "s-",
        label="ended at the reward termination",
    )
    rates.set(
        xlabel="environment steps", ylabel="share of the last 50 episodes", ylim=(-0.03, 1.03)
    )
    rates.legend(loc="upper left", fontsize=8)
    ret.plot(steps, [float(r["return_50"]) for r in rows], "o-", color="black")
    ret.set(xlabel="environment steps", ylabel="return, last 50 episodes")
    for ax in (rates, ret):
        ax.grid(alpha=0.3)
    fig.suptitle(f"SAC on train: {train_dir}", fontsize=9)
    out = train_dir / "learning_curve.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="ikq-plot", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_version_flag(ap)
    ap.add_argument(
        "run",
        type=Path,
        help="a run directory with summary.json and episodes.csv, or a training directory "
        "with progress.csv",
    )
    args = ap.parse_args(argv)
    try:
        if (args.run / "progress.csv").is_file():
            print(learning_curve(args.run))
            return 0
        for p in plot(args.run):
            print(p)
    except (OSError, KeyError, ValueError) as e:
        print(f"ikq-plot: {args.run}: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
