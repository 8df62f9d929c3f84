"""The committed run directories (`results/<name>/`, each written by `ikq-orchestrator run
--out results/<name>` or a script's `--out`) and the cell-level formatting every section shares."""

from __future__ import annotations

from pathlib import Path

from ikq_sim import summary as run_summary

SCENARIOS = ("middle", "partial-block", "far-away")


class Runs:
    """The run directories of one checkout: `repo/results/<name>/`."""

    def __init__(self, repo: Path):
        self.repo = repo
        self.dir = repo / "results"

    def has(self, name: str) -> bool:
        return (self.dir / name / "summary.json").is_file()

    def load(self, name: str) -> dict:
        """A run's summary, with `_dir` its path from the repository's root."""
        summary = run_summary.load(self.dir / name)
        summary["_dir"] = f"results/{name}"
        return summary

    def sweep(self, name: str) -> dict | None:
        """A scene sweep's summary (no `_dir`), or None where there is none."""
        return run_summary.load(self.dir / name) if self.has(name) else None


def pct(x) -> str:
    return "—" if x is None else f"{x:.0f}"


def rate(c: dict, key: str) -> str:
    """A cell's rate in %, with the Wilson 95 % interval the orchestrator computed (runs made
    before it did have none)."""
    if key not in c:
        return "—"
    if f"{key}_ci95" not in c:
        return f"{100 * c[key]:.0f} [—]"
    lo, hi = c[f"{key}_ci95"]
    return f"{100 * c[key]:.0f} [{100 * lo:.0f}–{100 * hi:.0f}]"


def cell(summary: dict, scenario: str, mode: str, n: int | None = None) -> dict | None:
    for c in summary["cells"]:
        if c["scenario"] == scenario and c["mode"] == mode and (n is None or c["n_points"] == n):
            return c
    return None


# The change after which a rerun gives other episodes although no parameter changed: the
# active-set solver (same optimum to ~1e-9, so trajectories part in the last digits and then
# wherever the episode is sensitive).
SOLVER_COMMIT = "f690c3c"


def since_then(runs: Runs, s: dict, experiment: str) -> str:
    """What has changed since a committed run was made, computed: defaults of the corrector
    that the experiment does not set and that differ now, and whether the run's orchestrator was
    built before SOLVER_COMMIT. Empty when nothing has."""
    import subprocess
    import tomllib

    import ikinqp

    if "corrector_params" not in s or all(c["mode"] != "ikinqp-rl" for c in s["cells"]):
        return ""  # runs of then (their section says so) or baseline only: no corrector
    now = ikinqp.Corrector().params()
    text = (runs.dir / s["_dir"].split("/", 1)[1] / "experiment.toml").read_text()
    overridden = tomllib.loads(text).get("corrector", {})

    def same(then, current) -> bool:
        # `qd1_rad_s` = [] means 0 for every joint (it was written out as seven zeros)
        if isinstance(then, list) and isinstance(current, list) and not (then and current):
            return not any(then) and not any(current)
        return then == current

    # the detour's settings do nothing in a run with detours off
    idle = (
        {k for k in now if k.startswith("detour_")}
        if s["corrector_params"].get("detour", "off") == "off"
        else set()
    )
    changed = [
        f"`{k}` {v} (now {now[k]})"
        for k, v in s["corrector_params"].items()
        if k in now and k not in overridden and k not in idle and not same(v, now[k])
    ]
    rev = s.get("provenance", {}).get("orchestrator", {}).get("git_revision")
    before_solver = rev is None or (
        subprocess.run(
            ["git", "merge-base", "--is-ancestor", SOLVER_COMMIT, rev], cwd=runs.repo, check=False
        ).returncode
        != 0
    )
    if not changed and not before_solver:
        return ""
    what = []
    if changed:
        what.append("defaults that have changed since: " + ", ".join(changed))
    if before_solver:
        what.append(f"the solver before the active-set one ({SOLVER_COMMIT})")
    return (
        " Made with " + "; and ".join(what) + f": a rerun of `{experiment}` gives other episodes."
    )


def run_line(runs: Runs, s: dict, experiment: str) -> str:
    r = s["run"]
    return (
        f"`{s['_dir']}`: `ikq-orchestrator run --experiment {experiment} --workers "
        f"{r['workers']}`, {r['counted']} episodes ({s['episodes_per_cell']} per cell) in "
        f"{r['wall_s'] / 60:.0f} min on {r['workers']} workers, {r['expired_leases']} expired "
        f"leases, {r['duplicate_results']} duplicate results." + since_then(runs, s, experiment)
    )
