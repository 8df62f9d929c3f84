"""Your own arm behind the corrector, from its MJCF or URDF: export its model, then run corrected
motion with it and let MuJoCo measure it on the file's own geometry.

    .venv/bin/ikq-export-model --mjcf my_arm.xml --base base --tip hand --velocity-rad-s 1.5 \\
        --out models/my_arm
    .venv/bin/python examples/own_arm.py --model models/my_arm --mjcf my_arm.xml \\
        --base base --tip hand

A seeded random policy picks goal poses across the joint ranges, a 10 cm box stands where its
way crosses, every proposal is corrected, and the certified points become the arm's joints
(`ikq_sim.export.own_arm_check`: kinematics, no controller). It prints MuJoCo's closest distance
between the arm and the box, the file's fixed bodies and the arm's own checked pairs, and
exits 1 if anything touched or came inside the buffer. robosuite's IIWA MJCF and Panda URDF
work as they ship (python-sim/tests/test_any_arm.py exports and runs both).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import ikinqp
from ikq_sim.export import own_arm_check


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--model", type=Path, required=True, help="the exported model directory")
    source = ap.add_mutually_exclusive_group(required=True)
    source.add_argument("--mjcf", type=Path, metavar="FILE", help="the arm's MJCF")
    source.add_argument("--urdf", type=Path, metavar="FILE", help="the arm's URDF")
    ap.add_argument("--base", required=True, help="the base body, as exported")
    ap.add_argument("--tip", required=True, help="the tip body, as exported")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--steps", type=int, default=200, help="control steps per episode")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.steps < 1:
        ap.error("--episodes and --steps must be at least 1")
    buffer_m = ikinqp.Corrector(str(args.model)).params()["buffer_m"]
    out = own_arm_check.run(
        args.model,
        args.mjcf or args.urdf,
        args.base,
        args.tip,
        urdf=args.urdf is not None,
        episodes=args.episodes,
        steps=args.steps,
        seed=args.seed,
    )
    print(
        f"{out.episodes} episodes, {out.steps} corrected steps ({out.shaped} shaped by a limit), "
        f"replies {out.statuses}; {out.goals_reached} of {out.episodes} goals reached\n"
        f"MuJoCo: {out.collisions} episodes touching, closest {out.closest_m:.4f} m "
        f"({out.closest_pair}); buffer {buffer_m} m"
    )
    return 1 if out.collisions or out.closest_m < buffer_m else 0


if __name__ == "__main__":
    sys.exit(main())
