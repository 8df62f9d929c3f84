"""`ikq-export-model`: the corrector's model of an arm, from robosuite's task
(`--robosuite NAME`, `ikq_sim.export.robot_model`) or from the arm's own file (`--mjcf FILE`,
`--urdf FILE`, `ikq_sim.export.any_arm`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ikq_sim import task_model
from ikq_sim.export import any_arm, robot_model
from ikq_sim.provenance import add_version_flag

ABOUT_OWN = """
With --mjcf FILE or --urdf FILE (and --base, --tip) the arm comes from its own file instead: the
chain from --base down to --tip, capsules fitted to its collision geometry, the
allowed-collision matrix sampled the same way, the file's other fixed geoms as the cell, the
start (--home) and failsafe (--failsafe) poses checked (docs/corrector.md, the robot models).
"""


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="ikq-export-model",
        description=robot_model.__doc__ + ABOUT_OWN,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_version_flag(ap)
    source = ap.add_mutually_exclusive_group()
    source.add_argument(
        "--robosuite",
        "--robot",
        dest="robot",
        metavar="NAME",
        help="which arm: a task arm (kinova3, panda: their hand-written definitions) or any "
        "of robosuite's single arms by class name (IIWA, Jaco, Sawyer, UR5e, ...; any case), "
        f"derived from its MJCF and put in the reach task (default: {task_model.DEFAULT_ARM})",
    )
    source.add_argument(
        "--mjcf",
        type=Path,
        metavar="FILE",
        help="any serial arm from its MJCF (with --base, --tip)",
    )
    source.add_argument(
        "--urdf",
        type=Path,
        metavar="FILE",
        help="any serial arm from its URDF (with --base, --tip)",
    )
    ap.add_argument(
        "--gripper",
        help="a derived arm's robosuite gripper class (default: the robot's own, e.g. "
        "Robotiq140Gripper for the IIWA)",
    )
    own = ap.add_argument_group("an arm from its own file (--mjcf, --urdf: ikq_sim.export.any_arm)")
    own.add_argument("--base", metavar="BODY", help="the arm's base body (a URDF's link)")
    own.add_argument(
        "--tip", metavar="BODY", help="its last body: what hangs below it is the eef (a gripper)"
    )
    own.add_argument("--name", help="the model's name (default: the file's model or robot name)")
    own.add_argument(
        "--home",
        metavar="Q",
        help="the start pose, comma-separated rad (default: the file's keyframe `home`, else "
        "its default pose)",
    )
    own.add_argument(
        "--failsafe",
        metavar="Q[;Q;Q]",
        help="the failsafe pose, comma-separated rad, or three separated by ';' (the presets "
        "left, center, right; with no table the corrector heads for the nearest one clear of "
        "the buffer) (default: --home)",
    )
    own.add_argument(
        "--tool",
        metavar="AX,AY,AZ,BX,BY,BZ,R",
        help="a held tool: the capsule from A to B with radius R (m), in the --tip body's frame; "
        'the eef\'s last capsule, named "tool" (ikinqp.Corrector(model, tool=False) leaves it '
        "out), sampled and measured with the eef",
    )
    own.add_argument(
        "--velocity-rad-s",
        metavar="V",
        help="joint speed limits, one value or one per joint (default: a URDF's <limit "
        "velocity>; required for an MJCF, which has none)",
    )
    ap.add_argument(
        "--out",
        type=Path,
        required=True,
        help="output directory (the shipped models are services/ikinqp/models/<name>; "
        "nothing is overwritten unless named here)",
    )
    return ap


def main(argv=None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    out = args.out
    own_file = args.mjcf or args.urdf
    if own_file is None:
        used = [
            f
            for f in ("base", "tip", "name", "home", "failsafe", "velocity_rad_s", "tool")
            if getattr(args, f) is not None
        ]
        if used:
            ap.error(f"--{used[0].replace('_', '-')} is for --mjcf / --urdf")
        try:
            arm = robot_model.resolve_arm(args.robot or task_model.DEFAULT_ARM, args.gripper)
        except ValueError as e:
            ap.error(str(e))
        scene = robot_model.export(out, arm)
    else:
        if args.base is None or args.tip is None or args.gripper is not None:
            ap.error("--mjcf / --urdf need --base and --tip (and take no --gripper)")
        try:
            scene = any_arm.export(
                out,
                own_file,
                args.base,
                args.tip,
                urdf=args.urdf is not None,
                name=args.name,
                home=args.home,
                failsafe=args.failsafe,
                velocity_rad_s=args.velocity_rad_s,
                tool=args.tool,
            )
        except (ValueError, RuntimeError) as e:
            print(f"ikq-export-model: {e}", file=sys.stderr)
            return 2
    srdf = (out / scene["self_collision"]["srdf"]).read_text()
    never, touch = srdf.count('reason="Never"'), srdf.count('reason="NeverTouch"')
    narrowed = srdf.count('reason="NarrowedRange"')
    written = out.glob(scene["model"] + ".*")
    print(
        f"ikq-export-model: wrote {', '.join(sorted(p.name for p in written))} into {out}; "
        f"{scene['self_collision']['checked_pairs']} self pairs checked, "
        f"{never} never close, {touch} never touch but too close for capsules, {narrowed} kept "
        "apart by a narrowed joint range"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
