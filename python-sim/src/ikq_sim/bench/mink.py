"""iKinQP beside mink on the same contact-rich scenes, measured in one run.

    bash scripts/bench_vs_mink.sh            # sets up .venv-mink, exports the scene, runs both

Two steps, two environments (robosuite pins an old mink; mink's own DAQP solver needs numpy 2):

- `export DIR` (in .venv, with robosuite): the reach task's MuJoCo model with one 10 cm cube
  (`DIR/scene.xml`: the arm, its gripper closed on the peg, the table) and the names the bench
  needs (`DIR/scene.json`).
- `bench DIR` (in .venv-mink: mink, daqp, mujoco, numpy and the `ikinqp` module): the scenes of
  `cargo bench -p ikinqp`'s contact-rich workload, rebuilt with the module (a cube moved in from
  each of links 2-7 along 20 directions until MuJoCo puts it 3 cm from the arm at the start
  pose, the proposal a 0.2 rad step of every joint before the link towards it; kept where the
  correction needs its solver). Each scene goes through
  - ours: `ikinqp.Corrector.correct` (10 steps of 0.05 s and the exact check of every point),
    called from Python with the scene's cube as an `ikinqp.Scene` made before the timer starts,
    as mink's limits are;
  - mink: 10 calls of `mink.solve_ik` with `dt = 0.05` s and DAQP, each followed by
    `integrate_inplace`; a `PostureTask` on the arm towards the same straight-line reference
    ours tracks (q0 + k/10 (q1 - q0) at step k), the gripper frozen (`DofFreezingTask`),
    `ConfigurationLimit`, and `CollisionAvoidanceLimit` between every robot collision geom and
    the cube and the table with ours' buffer (`minimum_distance_from_collisions` = `buffer_m`) and
    influence distance (`collision_detection_distance` = `influence_m`), mink's default gain.
  Both are timed per correction (10 steps) and judged by MuJoCo's `mj_geomDistance` between
  the robot's collision geoms and the cube and the table at every configuration each reached.

Writes `OUT/summary.json` and `OUT/table.md` (default `results/bench-vs-mink`).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

from ikq_sim.env.metrics import geom_distance  # mj_geomDistance's spurious 0.0

CUBE_HALF_M = 0.05
DIRECTIONS = 20  # per link, a Fibonacci lattice over the sphere (the Rust bench: 10)
SIDES = ("ours", "mink", "mink_typed")
STEPS = 10
DT_S = 0.05
PARKED_M = (0.0, 0.0, -5.0)


# ---- export (robosuite) ----------------------------------------------------------------------
def export(out: Path) -> None:
    import mujoco

    from ikq_sim import task_model
    from ikq_sim.env.reach_env import ReachPegEnv
    from ikq_sim.env.scenario import Box, load

    base = load("middle")
    cube = Box(id="cube", center_m=PARKED_M, half_extents_m=(CUBE_HALF_M,) * 3)
    scenario = type(base)(
        name="bench-vs-mink", target=base.target, obstacles=(cube,), noise_rad=0.0
    )
    env = ReachPegEnv(scenario)
    env.seed_episode(0)
    env.reset()
    m, d = env.mj_model, env.mj_data
    geoms = env.scene_geoms

    def names(ids) -> list[str]:
        return [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g)) for g in ids]

    (cube_body,) = env.obstacle_body_ids
    out.mkdir(parents=True, exist_ok=True)
    (out / "scene.xml").write_text(env.model.get_xml())
    doc = {
        "robot_geoms": names(geoms.robot_geoms),
        "env_geoms": names(geoms.env_geoms),
        "cube_body": mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, cube_body),
        "cube_geoms": names(geoms.obstacle_geoms[cube_body]),
        "arm_joints": [task_model.ROBOT_PREFIX + j for j in task_model.KINOVA3.joints],
        "qpos": d.qpos.tolist(),  # the reset state: the gripper closed on the peg
        "home_rad": list(scenario.initial_q_rad),
    }
    (out / "scene.json").write_text(json.dumps(doc, indent=1))
    print(f"bench_vs_mink: exported {out / 'scene.xml'} ({m.ngeom} geoms)", file=sys.stderr)


# ---- the scenes (the ikinqp module) ----------------------------------------------------------
def cube(center) -> dict:
    return {
        "id": "cube",
        "center_m": [float(x) for x in center],
        "half_extents_m": [CUBE_HALF_M] * 3,
        "quat_wxyz": [1.0, 0.0, 0.0, 0.0],
    }


def scenes(corrector, q0: np.ndarray, cube_gap_m) -> list[tuple[np.ndarray, dict]]:
    """(q1, cube) for each contact-rich scene, built as benches/correction.rs builds its
    contact_rich_scenes, but moved in until `cube_gap_m(center)` (MuJoCo's distance from the arm
    at q0 to a cube there) is under 3 cm."""

    def link_positions(q) -> np.ndarray:
        return np.array([link["position_m"] for link in corrector.fk(q)["links"]])

    frames = link_positions(q0)
    golden = math.pi * (3.0 - math.sqrt(5.0))
    out = []
    for link in range(2, 8):
        origin = frames[link]
        for k in range(DIRECTIONS):
            z = 1.0 - 2.0 * (k + 0.5) / DIRECTIONS
            r = math.sqrt(1.0 - z * z)
            direction = np.array([r * math.cos(golden * k), r * math.sin(golden * k), z])

            def gap(s: float, origin=origin, direction=direction) -> float:
                return cube_gap_m(origin + direction * s)

            if gap(0.5) < 0.03:
                continue
            s = next((0.5 - 0.003 * i for i in range(100) if gap(0.5 - 0.003 * i) < 0.03), None)
            if s is None:
                continue
            q1 = q0.copy()
            for j in range(min(link, 7)):
                dq = q0.copy()
                dq[j] += 1e-4
                moved = link_positions(dq)[link] - origin
                q1[j] += math.copysign(0.2, float(moved @ direction))
            box = cube(origin + direction * s)
            c = corrector.correct(q0, np.zeros(7), q1, [box])
            if c.status != "failsafe" and c.solver_steps > 0:
                out.append((q1, box))
    return out


# ---- the bench (mink) ------------------------------------------------------------------------
class Scene:
    """The exported MuJoCo model, a measuring copy of its data, and the geoms by role."""

    def __init__(self, directory: Path):
        import mujoco

        self.mujoco = mujoco
        doc = json.loads((directory / "scene.json").read_text())
        self.model = mujoco.MjModel.from_xml_path(str(directory / "scene.xml"))
        self.data = mujoco.MjData(self.model)
        self.doc = doc

        def geom(name: str) -> int:
            return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, name)

        self.robot = [geom(n) for n in doc["robot_geoms"]]
        self.cube = [geom(n) for n in doc["cube_geoms"]]
        self.world = [geom(n) for n in doc["env_geoms"]] + self.cube
        self.cube_body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, doc["cube_body"])
        self.arm_qpos = np.array(
            [
                self.model.jnt_qposadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, j)]
                for j in doc["arm_joints"]
            ]
        )
        self.qpos = np.array(doc["qpos"])

    def place_cube(self, center) -> None:
        self.model.body_pos[self.cube_body] = center

    def full_q(self, arm_q) -> np.ndarray:
        q = self.qpos.copy()
        q[self.arm_qpos] = arm_q
        return q

    def clearance_m(self, arm_q, world=None) -> float:
        """MuJoCo's distance between the robot's collision geoms and `world` (default: the cube
        and the table)."""
        mj, m, d = self.mujoco, self.model, self.data
        d.qpos[:] = self.full_q(arm_q)
        mj.mj_kinematics(m, d)
        fromto = np.zeros(6)
        return min(
            geom_distance(m, d, a, b, 0.5, fromto)
            for a in self.robot
            for b in (self.world if world is None else world)
        )

    def cube_gap_m(self, arm_q, center) -> float:
        """MuJoCo's distance from the robot at arm_q to the cube placed at `center`."""
        self.place_cube(center)
        return self.clearance_m(arm_q, self.cube)


def mink_correction(scene: Scene, q0, q1, buffer_m: float, influence_m: float, typed: bool):
    """10 steps of mink toward the straight-line reference; the arm configurations and seconds.

    `typed`: reorder each of mink's collision pairs so the first geom's type is the lower one.
    MuJoCo 3.3.7's `mj_geomDistance(g1, g2)` returns `fromto` from the geom of the lower type to
    the other, whatever the argument order: for a robot mesh (type 7) and a box (6), from the box
    to the mesh. mink 1.1.0 reads it as from g1 to g2 and puts the robot geom first, so its
    distance rate has the wrong sign for those pairs (measured at a scene's start: mink's
    predicted rate +0.153 m/s, finite differences -0.153 m/s) and its limit pushes the arm in.
    Stock mink is `typed=False`; `typed=True` is that one-line repair, to show what mink does
    once its constraint points the right way."""
    import mink

    m = scene.model
    robot, world = scene.doc["robot_geoms"], scene.doc["env_geoms"] + scene.doc["cube_geoms"]
    collision = mink.CollisionAvoidanceLimit(
        m,
        geom_pairs=[(robot, world)],
        minimum_distance_from_collisions=buffer_m,
        collision_detection_distance=influence_m,
    )
    if typed:
        collision.geom_id_pairs = [
            (a, b) if m.geom_type[a] <= m.geom_type[b] else (b, a)
            for a, b in collision.geom_id_pairs
        ]
    configuration = mink.Configuration(m, scene.full_q(q0))
    arm_dofs = {int(m.jnt_dofadr[m.jnt_qposadr.tolist().index(a)]) for a in scene.arm_qpos}
    frozen = [i for i in range(m.nv) if i not in arm_dofs]
    posture = mink.PostureTask(m, cost=1.0)
    limits = [mink.ConfigurationLimit(m), collision]
    constraints = [mink.DofFreezingTask(m, dof_indices=frozen)]
    reached = [np.asarray(q0, float)]
    t0 = time.perf_counter()
    for k in range(1, STEPS + 1):
        posture.set_target(scene.full_q(q0 + k / STEPS * (q1 - q0)))
        velocity = mink.solve_ik(
            configuration, [posture], DT_S, "daqp", limits=limits, constraints=constraints
        )
        configuration.integrate_inplace(velocity, DT_S)
        reached.append(configuration.q[scene.arm_qpos].copy())
    return reached, time.perf_counter() - t0


def bench(directory: Path, out: Path, repeats: int) -> int:
    import ikinqp
    import mink  # noqa: F401 - fail early when the environment lacks it
    import mujoco

    scene = Scene(directory)
    corrector = ikinqp.Corrector()
    params = corrector.params()
    buffer_m, influence_m = float(params["buffer_m"]), float(params["influence_m"])
    q0 = np.array(scene.doc["home_rad"])
    cases = scenes(corrector, q0, lambda center: scene.cube_gap_m(q0, center))
    print(f"bench_vs_mink: {len(cases)} contact-rich scenes", file=sys.stderr)
    rows = []
    for i, (q1, box) in enumerate(cases):
        scene.place_cube(box["center_m"])
        times: dict[str, list[float]] = {who: [] for who in SIDES}
        # each side's set-up for the scene is outside its timer: ours' obstacles checked and
        # converted once (a `Scene`), mink's limits and configuration built before its timer
        # starts (mink_correction)
        obstacles = ikinqp.Scene([box])
        for _ in range(repeats):  # interleaved, so all see the same machine
            t0 = time.perf_counter()
            c = corrector.correct(q0, np.zeros(7), q1, obstacles)
            times["ours"].append(time.perf_counter() - t0)
            reached = {"ours": list(c.q_rad)}  # the start included: ours may stop at it
            for who, typed in (("mink", False), ("mink_typed", True)):
                reached[who], dt = mink_correction(scene, q0, q1, buffer_m, influence_m, typed)
                times[who].append(dt)
        row = {"scene": i, "ours_solve_us": c.solve_time_us}
        for who in SIDES:
            row[f"{who}_ms"] = 1e3 * float(np.median(times[who]))
            row[f"{who}_min_distance_m"] = min(scene.clearance_m(q) for q in reached[who])
            row[f"{who}_progress_rad"] = float(np.linalg.norm(reached[who][-1] - q0))
        rows.append(row)
        print(
            f"  scene {i:2d}: "
            + "; ".join(
                f"{who} {row[f'{who}_ms']:.3f} ms, {row[f'{who}_min_distance_m']:+.4f} m"
                for who in SIDES
            ),
            file=sys.stderr,
        )
    summary = summarize(rows, buffer_m, influence_m, repeats)
    summary["versions"] = {
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "mink": _version("mink"),
        "daqp": _version("daqp"),
        "ikinqp": _version("ikinqp"),
        "machine": f"{platform.machine()}, {_cpus()} CPUs",
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps({**summary, "scenes": rows}, indent=1) + "\n")
    (out / "table.md").write_text(table(summary))
    print(table(summary), end="")
    return 0


def _version(dist: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "unknown"


def _cpus() -> int:
    import os

    return os.cpu_count() or 0


def summarize(rows: list[dict], buffer_m: float, influence_m: float, repeats: int) -> dict:
    def col(key):
        return np.array([r[key] for r in rows])

    ratio = col("mink_ms") / col("ours_ms")
    out = {"scenes_n": len(rows), "buffer_m": buffer_m, "influence_m": influence_m}
    out["repeats"] = repeats
    for who in SIDES:
        t, dmin = col(f"{who}_ms"), col(f"{who}_min_distance_m")
        out[who] = {
            "p50_ms": float(np.percentile(t, 50)),
            "p99_ms": float(np.percentile(t, 99)),
            "min_distance_m": float(dmin.min()),
            "below_buffer": int((dmin < buffer_m).sum()),
            "penetrating": int((dmin < 0).sum()),
            "median_progress_rad": float(np.median(col(f"{who}_progress_rad"))),
        }
    out["ratio_p50"] = float(np.median(ratio))
    out["ratio_min"] = float(ratio.min())
    return out


LABELS = {
    "ours": "iKinQP (ours)",
    "mink": "mink 1.1.0 + DAQP",
    "mink_typed": "mink + DAQP, pairs reordered by geom type",
}


def table(s: dict) -> str:
    rows = "".join(
        f"| {LABELS[who]} | {s[who]['p50_ms']:.3f} | {s[who]['p99_ms']:.3f} | "
        f"{s[who]['min_distance_m']:.4f} | {s[who]['below_buffer']} | {s[who]['penetrating']} | "
        f"{s[who]['median_progress_rad']:.3f} |\n"
        for who in SIDES
    )
    return (
        f"{s['scenes_n']} contact-rich scenes, one correction = 10 steps of 0.05 s, buffer "
        f"{s['buffer_m']} m, both called from Python on one machine in one run (median of "
        f"{s['repeats']} per scene):\n\n"
        "| | per correction p50 (ms) | p99 (ms) | closest MuJoCo distance (m) | scenes inside "
        "the buffer | scenes penetrating | median joint progress (rad) |\n"
        "|---|---:|---:|---:|---:|---:|---:|\n"
        f"{rows}\n"
        f"mink / ours per scene: median {s['ratio_p50']:.1f}x, lowest {s['ratio_min']:.1f}x.\n"
    )


def main(argv=None, repo=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("export", help="write the MuJoCo scene (needs robosuite: .venv)")
    e.add_argument("dir", type=Path)
    b = sub.add_parser("bench", help="run both on the scenes (needs mink: .venv-mink)")
    b.add_argument("dir", type=Path)
    b.add_argument("--out", type=Path, default=Path("results/bench-vs-mink"))
    b.add_argument("--repeats", type=int, default=5, help="timed corrections per scene and side")
    args = p.parse_args(argv)
    if args.command == "export":
        export(args.dir)
        return 0
    if args.repeats < 1:
        p.error("--repeats must be >= 1")
    return bench(args.dir, args.out, args.repeats)


if __name__ == "__main__":
    sys.exit(main())
