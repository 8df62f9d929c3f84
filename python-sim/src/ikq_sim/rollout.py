"""`ikq-rollout`: evaluate the policy on one or more scenarios from the command line, without
writing an experiment file. A thin front of `ikq-orchestrator run`: it writes the experiment
its flags describe and runs it (registry, corrector and --workers workers on loopback), so a
rollout is the same episodes, the same resolved corrector parameters and the same outputs
(`summary.json`, `episodes.csv`, `table.md`, `experiment.toml`) as any experiment run, and
then draws its figures (`ikq-plot`) into the run directory.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from ikq_sim.modes import Mode
from ikq_sim.provenance import add_version_flag

MODES = tuple(Mode)


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        prog="ikq-rollout",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_version_flag(p)
    from ikq_sim.env.scenario import SHIPPED

    p.add_argument(
        "--scenario",
        required=True,
        action="append",
        help=f"a shipped name ({', '.join(SHIPPED)}) or a TOML path; repeat for several (a "
        "cell each)",
    )
    p.add_argument(
        "--modes",
        choices=MODES,
        nargs="+",
        action="extend",
        metavar="MODE",
        help="baseline: the policy alone; ikinqp-rl: every proposal corrected (Algorithm 1); "
        "shield: the policy's action unless a verified brake is needed (docs/shield.md); "
        "one or more (default: baseline). Not the Zenoh session mode (that is "
        "ikq-orchestrator's --mode)",
    )
    # The old spelling, kept for scripts: it read like the orchestrator's Zenoh --mode.
    p.add_argument("--mode", dest="modes", choices=MODES, action="append", help=argparse.SUPPRESS)
    p.add_argument(
        "--n-points",
        type=int,
        default=7,
        help="ikinqp-rl: corrected points executed per proposal after the start point, at "
        "most the points of one correction (t1_s / dt_s + 1: 11 by default, = all); default "
        "7, the paper's (our configuration, experiments/table1.toml: 2)",
    )
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="ikinqp-rl and shield: override a corrector parameter (JSON value, e.g. "
        "buffer_m=0.03 or tracking_model=velocity); unset ones are the robot's defaults "
        "(`ikq-corrector params`)",
    )
    p.add_argument("--episodes", type=int, default=100, help="episodes per cell")
    p.add_argument("--seed", type=int, default=0, help="episode i uses seed + i")
    p.add_argument(
        "--workers", type=int, default=2, help="local workers (default 2, as ikq-orchestrator run)"
    )
    p.add_argument("--out", type=Path, default=None, help="output directory (default: runs/...)")
    p.add_argument(
        "--policy",
        default=None,
        metavar="SPEC",
        help="an exported actor (.npz) or module:factory (factory(robot) from a module on "
        "PYTHONPATH, returning an object with act(obs)); default: the robot's shipped policy",
    )
    p.add_argument(
        "--orchestrator-bin",
        type=Path,
        default=None,
        help="the ikq-orchestrator binary (default: IKQ_ORCHESTRATOR_BIN, PATH, or the "
        "workspace's target/{release,debug})",
    )
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    args.modes = list(dict.fromkeys(args.modes or [Mode.BASELINE]))
    if args.episodes <= 0:
        p.error("--episodes must be > 0")
    if args.n_points < 1:  # its upper bound, the points of one correction, is the experiment's
        p.error("--n-points must be >= 1")
    args.overrides = {}
    for item in args.param:
        key, sep, value = item.partition("=")
        if not sep:
            p.error(f"--param {item!r}: expected KEY=VALUE")
        try:
            args.overrides[key] = json.loads(value)
        except json.JSONDecodeError:
            args.overrides[key] = value  # a bare string, e.g. tracking_model=pd
    return args


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise ValueError(f"cannot write {v!r} into an experiment file")


def experiment_toml(args, scenarios: list[str]) -> str:
    """The experiment the flags describe (scenario paths made absolute: the orchestrator reads
    them relative to the experiment file)."""
    lines = [
        "# written by ikq-rollout",
        'name = "rollout"',
        f"episodes = {args.episodes}",
        f"seed = {args.seed}",
        f"modes = {_toml_value(args.modes)}",
        f"scenarios = {_toml_value(scenarios)}",
        f"n_points = [{args.n_points}]",
        *([f"policy = {_toml_value(args.policy)}"] if args.policy else []),
        "",
        "[corrector]",
    ]
    lines += [f"{k} = {_toml_value(v)}" for k, v in args.overrides.items()]
    return "\n".join(lines) + "\n"


def find_orchestrator(explicit: Path | None) -> Path:
    from ikq_sim.corrected import find_binary

    return explicit or find_binary("ikq-orchestrator", "IKQ_ORCHESTRATOR_BIN")


def main(argv=None) -> int:
    args = parse_args(argv)
    from ikq_sim.env.scenario import SHIPPED, ScenarioError, load
    from ikq_sim.policy.load import is_factory

    if args.policy and not is_factory(args.policy):
        args.policy = str(Path(args.policy).resolve())  # the experiment file lives elsewhere
    scenarios = []
    try:
        for s in args.scenario:
            load(s)  # a clean error naming the field, before anything starts
            scenarios.append(s if s in SHIPPED else str(Path(s).resolve()))
        orchestrator = find_orchestrator(args.orchestrator_bin)
        text = experiment_toml(args, scenarios)
    except (ScenarioError, FileNotFoundError, ValueError) as e:
        print(f"ikq-rollout: {e}", file=sys.stderr)
        return 2
    out = args.out or Path("runs") / f"rollout-{time.strftime('%Y%m%d-%H%M%S')}"
    out.parent.mkdir(parents=True, exist_ok=True)
    experiment = out.parent / f".{out.name}.rollout.toml"
    experiment.write_text(text)
    cmd = [str(orchestrator), "run", "--experiment", str(experiment), "--out", str(out)]
    cmd += ["--workers", str(args.workers)]
    if args.no_progress:
        cmd.append("--no-progress")
    try:
        code = subprocess.call(cmd)
    finally:
        experiment.unlink(missing_ok=True)
    if code != 0:
        return code
    from ikq_sim.plots import figures

    drawn = ", ".join(p.name for p in figures(out, None, ("png",)))
    print(
        f"ikq-rollout: results in {out} (the experiment it ran: experiment.toml; figures: {drawn})",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
