"""`ikq-plot`: figures for a paper from run directories (as `ikq-orchestrator` writes them).

For a run with several conditions (Table I):
  closest_distance  per condition, every episode's closest distance to collision as a strip
                    with a box per mode, one shared y-axis, the 0.015 m buffer as a line;
  rates             collision % and task success % (at the episode's end) per condition and
                    mode, Wilson 95 % intervals, every value written on its bar (a bar of 0
                    drawn as its outline), and the paper's Table I values as black markers
                    where the run is the paper's experiment (`--paper`).
For a run of one condition at several n (the n-sweep):
  n_sweep           success at the end and at any step, with intervals, and the closest
                    distance, against n, with the paper's Appendix B points (`--paper`).
For a training directory (`ikq-train --out`, with progress.csv):
  learning_curve    success, reward termination and return per checkpoint.

`--paper auto` (the default) draws the paper's values only on a run of the paper's experiment:
its conditions (the shipped `middle`, `partial-block`, `far-away`) with the shipped policy and
arm; `on` always, `off` never.

Each figure is written in every --format (png at 200 dpi, pdf as vectors) into the run's own
directory, or into --out as <run name>-<figure>.<format>.

    ikq-plot results/table1-paper
    ikq-plot results/table1 results/n-sweep --out figures --format png,pdf
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from ikq_sim import paper
from ikq_sim import summary as run_summary
from ikq_sim.provenance import add_version_flag

BUFFER_M = 0.015
FORMATS = ("png", "pdf", "svg")
PNG_DPI = 200


def label(mode: str, n: str | int | None) -> str:
    return mode if mode == "baseline" or n in (None, "") else f"{mode} n={n}"


def load(run: Path) -> tuple[list[dict], list[dict]]:
    summary = run_summary.load(run)
    with (run / "episodes.csv").open() as f:
        episodes = list(csv.DictReader(f))
    return summary["cells"], episodes


PAPER_CHOICES = ("auto", "on", "off")


def is_paper_run(run: Path) -> bool:
    """The run is of the paper's experiment: every scenario a shipped condition of its Table I
    (by name, not a file), the shipped policy (no `policy`), the default arm."""
    import tomllib

    from ikq_sim import task_model

    summary = run_summary.load(run)
    text = summary.get("provenance", {}).get("experiment_toml")
    if not text:
        return False
    experiment = tomllib.loads(text)
    scenarios = experiment.get("scenarios", [])
    robots = set(summary.get("corrector_params_by_robot", {task_model.DEFAULT_ARM: None}))
    return (
        "policy" not in experiment
        and bool(scenarios)
        and all(s in paper.TABLE1 for s in scenarios)
        and robots <= {task_model.DEFAULT_ARM}
    )


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 9, "axes.titlesize": 10, "pdf.fonttype": 42})
    return plt


def save(fig, out_dir: Path, stem: str, formats: tuple[str, ...]) -> list[Path]:
    paths = []
    for fmt in formats:
        p = out_dir / f"{stem}.{fmt}"
        fig.savefig(p, dpi=PNG_DPI if fmt == "png" else None, bbox_inches="tight")
        paths.append(p)
    return paths


def interval(cell: dict, key: str) -> tuple[float, float, float]:
    """A rate in % and its distance to the Wilson bounds below and above (none for runs made
    before the orchestrator wrote intervals)."""
    value = 100 * (cell.get(key) or 0.0)
    lo, hi = (100 * x for x in cell.get(f"{key}_ci95", [value / 100] * 2))
    # (Wilson's bound at 0 or n episodes can round to a hair inside the value)
    return value, max(value - lo, 0.0), max(hi - value, 0.0)


def find(cells: list[dict], scenario: str, series: str) -> dict | None:
    return next(
        (
            c
            for c in cells
            if c["scenario"] == scenario and label(c["mode"], c["n_points"]) == series
        ),
        None,
    )


def is_sweep(cells: list[dict]) -> bool:
    """One condition, corrected only, several n."""
    corrected = [c for c in cells if c["mode"] != "baseline"]
    return (
        len({c["scenario"] for c in cells}) == 1
        and len(corrected) == len(cells)
        and len({c["n_points"] for c in corrected}) > 1
    )


def legend_below(fig, axes) -> None:
    """One legend for the figure, under the axes, each label once: never on the data."""
    entries: dict = {}
    for ax in axes:
        for handle, text in zip(*ax.get_legend_handles_labels(), strict=True):
            entries.setdefault(text, handle)
    fig.legend(
        entries.values(),
        entries.keys(),
        loc="lower center",
        ncol=min(len(entries), 5),
        frameon=False,
        bbox_to_anchor=(0.5, -0.15),
    )


def closest_distance(plt, name: str, cells: list[dict], episodes: list[dict]):
    scenarios = list(dict.fromkeys(c["scenario"] for c in cells))
    series = list(dict.fromkeys(label(c["mode"], c["n_points"]) for c in cells))
    colors = {s: plt.cm.tab10(i % 10) for i, s in enumerate(series)}
    fig, axes = plt.subplots(
        1, len(scenarios), figsize=(3.2 * len(scenarios), 3.4), sharey=True, squeeze=False
    )
    for ax, scenario in zip(axes[0], scenarios, strict=True):
        for i, s in enumerate(series):
            values = [
                float(e["min_distance_m"])
                for e in episodes
                if e["scenario"] == scenario and label(e["mode"], e["n_points"]) == s
            ]
            if not values:
                continue
            # a deterministic spread of the points across the strip's width
            xs = [i + 0.3 * ((k * 0.618034) % 1.0 - 0.5) for k in range(len(values))]
            ax.scatter(xs, values, s=6, color=colors[s], alpha=0.6, lw=0, label=s)
            ax.boxplot(
                values,
                positions=[i],
                widths=0.5,
                showfliers=False,
                medianprops={"color": "black"},
                boxprops={"color": "0.3"},
                whiskerprops={"color": "0.3"},
                capprops={"color": "0.3"},
            )
        ax.axhline(BUFFER_M, color="tab:red", lw=1.0, ls="--", label="buffer 0.015 m")
        ax.axhline(0.0, color="black", lw=0.6)
        ax.set_xticks(range(len(series)), [s.replace(" ", "\n") for s in series])
        ax.set_xlim(-0.6, len(series) - 0.4)
        ax.set_title(scenario)
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].set_ylabel("closest distance to collision (m)")
    legend_below(fig, axes[0][:1])
    fig.suptitle(f"{name}: closest distance per episode (MuJoCo geometry; box: quartiles)")
    fig.tight_layout()
    return fig


def rates(plt, name: str, cells: list[dict], paper_marks: bool = True):
    scenarios = list(dict.fromkeys(c["scenario"] for c in cells))
    series = list(dict.fromkeys(label(c["mode"], c["n_points"]) for c in cells))
    colors = {s: plt.cm.tab10(i % 10) for i, s in enumerate(series)}
    width = 0.8 / max(len(series), 1)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    panels = (
        ("collision_rate", "collision", "baseline", "collision"),
        ("success_rate", "task success at the episode's end", None, "success"),
    )
    for ax, (key, title, paper_baseline_key, paper_key) in zip(axes, panels, strict=True):
        for i, s in enumerate(series):
            xs, values, low, high, marks = [], [], [], [], []
            for j, scenario in enumerate(scenarios):
                cell = find(cells, scenario, s)
                if cell is None:
                    continue
                v, lo, hi = interval(cell, key)
                x = j + (i - (len(series) - 1) / 2) * width
                xs.append(x)
                values.append(v)
                low.append(lo)
                high.append(hi)
                p = paper.TABLE1.get(scenario) if paper_marks else None
                if p is not None:
                    baseline = s == "baseline"
                    if baseline and paper_baseline_key:
                        marks.append((x, p[paper_baseline_key]))
                    elif not baseline:
                        marks.append((x, p[paper_key]))
            # the outline keeps a bar of 0 visible
            ax.bar(xs, values, width, color=colors[s], edgecolor=colors[s], lw=1.5, label=s)
            ax.errorbar(xs, values, yerr=[low, high], fmt="none", ecolor="black", lw=0.8, capsize=2)
            for x, v, hi in zip(xs, values, high, strict=True):
                ax.text(x, v + hi + 1.5, f"{v:.0f}", ha="center", va="bottom", fontsize=7)
            if marks:
                ax.plot(
                    *zip(*marks, strict=True),
                    "D",
                    color="black",
                    ms=4,
                    ls="none",
                    label="paper (Table I)",
                )
        ax.set_xticks(range(len(scenarios)), scenarios)
        ax.set_ylim(0, 112)
        ax.set_title(title)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("% of episodes (Wilson 95 % interval)")
    legend_below(fig, axes)
    fig.suptitle(f"{name}: rates per condition and mode")
    fig.tight_layout()
    return fig


def n_sweep(plt, name: str, cells: list[dict], paper_marks: bool = True):
    cells = sorted(cells, key=lambda c: c["n_points"])
    ns = [c["n_points"] for c in cells]
    fig, (rate_ax, dist_ax) = plt.subplots(1, 2, figsize=(10, 3.6))
    for key, text, style in (
        ("success_rate", "success at the episode's end", "o-"),
        ("success_any_step_rate", "success at any step", "s--"),
    ):
        if key not in cells[0]:
            continue
        v, lo, hi = zip(*(interval(c, key) for c in cells), strict=True)
        rate_ax.errorbar(ns, v, yerr=[lo, hi], fmt=style, ms=4, capsize=2, label=text)
    for table, marker, text in (
        (paper.N_SWEEP_20, "D", "paper, 20 episodes"),
        (paper.N_SWEEP_100, "*", "paper, 100 episodes"),
    ):
        pts = [(n, row[1]) for n, row in table.items() if row[1] is not None and paper_marks]
        if pts:
            rate_ax.plot(
                *zip(*pts, strict=True), marker, color="black", ms=5, ls="none", label=text
            )
    rate_ax.set(
        xlabel="n (corrected points executed per proposal)",
        ylabel="% of episodes",
        ylim=(-3, 105),
        xticks=ns,
    )
    dist_ax.plot(ns, [c["min_distance_m"] for c in cells], "o-", label="closest over episodes")
    pts = [(n, row[2]) for n, row in paper.N_SWEEP_100.items() if paper_marks]
    if pts:
        dist_ax.plot(
            *zip(*pts, strict=True),
            "*",
            color="black",
            ms=6,
            ls="none",
            label="paper, 100 episodes",
        )
    dist_ax.axhline(BUFFER_M, color="tab:red", lw=1.0, ls="--", label="buffer 0.015 m")
    dist_ax.set(
        xlabel="n (corrected points executed per proposal)",
        ylabel="closest distance to collision (m)",
        xticks=ns,
        ylim=(0, None),
    )
    for ax in (rate_ax, dist_ax):
        ax.grid(alpha=0.3)
    legend_below(fig, (rate_ax, dist_ax))
    fig.suptitle(f"{name}: {cells[0]['scenario']}, corrected, against n (Wilson 95 % intervals)")
    fig.tight_layout()
    return fig


def learning_curve(plt, train_dir: Path):
    """Success, goal termination and return over the last 50 training episodes, per checkpoint."""
    with (train_dir / "progress.csv").open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError("progress.csv has no checkpoints yet")
    steps = [int(r["steps"]) for r in rows]
    fig, (share, ret) = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    share.plot(steps, [float(r["success_rate_50"]) for r in rows], "o-", label="task success")
    share.plot(
        steps,
        [float(r["goal_termination_rate_50"]) for r in rows],
        "s-",
        label="ended at the reward termination",
    )
    share.set(
        xlabel="environment steps", ylabel="share of the last 50 episodes", ylim=(-0.03, 1.03)
    )
    share.legend(loc="upper left", fontsize=8)
    ret.plot(steps, [float(r["return_50"]) for r in rows], "o-", color="black")
    ret.set(xlabel="environment steps", ylabel="return, last 50 episodes")
    for ax in (share, ret):
        ax.grid(alpha=0.3)
    fig.suptitle(f"SAC on train: {train_dir}", fontsize=9)
    return fig


def figures(
    run: Path, out: Path | None, formats: tuple[str, ...], paper_marks: str = "auto"
) -> list[Path]:
    """Every figure `run` has data for, written as the module docstring says; the paper's
    values as `paper_marks` (`PAPER_CHOICES`) says."""
    if paper_marks not in PAPER_CHOICES:
        raise ValueError(f"--paper: {paper_marks!r}; valid: {', '.join(PAPER_CHOICES)}")
    plt = pyplot()
    out_dir = out if out is not None else run
    prefix = f"{run.name}-" if out is not None else ""
    if (run / "progress.csv").is_file():
        drawn = {"learning_curve": learning_curve(plt, run)}
    else:
        cells, episodes = load(run)
        if not cells:
            raise ValueError("summary.json has no cells")
        marks = paper_marks == "on" or (paper_marks == "auto" and is_paper_run(run))
        if is_sweep(cells):
            drawn = {"n_sweep": n_sweep(plt, run.name, cells, marks)}
        else:
            drawn = {
                "closest_distance": closest_distance(plt, run.name, cells, episodes),
                "rates": rates(plt, run.name, cells, marks),
            }
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for stem, fig in drawn.items():
        paths += save(fig, out_dir, prefix + stem, formats)
        plt.close(fig)
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="ikq-plot", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_version_flag(ap)
    ap.add_argument(
        "runs",
        type=Path,
        nargs="+",
        metavar="RUN",
        help="a run directory with summary.json and episodes.csv, or a training directory "
        "with progress.csv",
    )
    ap.add_argument("--out", type=Path, default=None, help="write here instead of into each run")
    ap.add_argument(
        "--format", default="png", help=f"comma-separated, of {', '.join(FORMATS)} (default png)"
    )
    ap.add_argument(
        "--paper",
        choices=PAPER_CHOICES,
        default="auto",
        help="the paper's values as markers: auto (default) only on a run of the paper's "
        "experiment (its conditions, the shipped policy and arm), on, off",
    )
    args = ap.parse_args(argv)
    formats = tuple(f.strip() for f in args.format.split(",") if f.strip())
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        ap.error(f"--format: {', '.join(bad) or 'none given'}: choose from {', '.join(FORMATS)}")
    for run in args.runs:
        try:
            for p in figures(run, args.out, formats, args.paper):
                print(p)
        except (OSError, KeyError, ValueError) as e:
            print(f"ikq-plot: {run}: {e}", file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
