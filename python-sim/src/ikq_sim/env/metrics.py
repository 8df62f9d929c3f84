"""Honest metrics from MuJoCo's own geometry: contacts at every substep and geom distances.

Robot geoms are the arm's collision meshes, the gripper's collision geoms and the peg. The
environment is the table, the mount (pedestal) and the obstacles; the yellow target may be
touched. Self-collision counts for arm links that are not neighbours in the chain (the gripper
and the peg count as one rigid link after the bracelet); gripper-internal contacts are ignored.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from ikq_sim import task_model

KINDS = (None, "env", "obstacle", "self")  # what SceneGeoms.kind_table's codes stand for


_NUDGES_M = tuple(
    tuple(scale * np.asarray(direction))
    for scale in (1e-9, 1e-8, 1e-7, 1e-6, 1e-5)
    for direction in ((1, -1, 1), (-1, 1, 1), (1, 1, -1))
)


def geom_distance(
    m: mujoco.MjModel, d: mujoco.MjData, g1: int, g2: int, distmax: float, fromto: np.ndarray
) -> float:
    """`mj_geomDistance`, guarded against its spurious exact 0.0.

    Measured here: MuJoCo's native CCD returns exactly 0.0 for some mesh pairs that are apart
    (forearm vs wrist 2: 9 of 300 configurations near the start pose, true distance 0.0585 m;
    mujoco issue #3383), deterministically for that pose. Moving the first geom by 1e-9 m gives
    the right answer, so a 0.0 is retried with such nudges, growing up to 1e-5 m (seen in a
    20-episode run: a 0.0 that survived 1e-8 m); the nudge's length is subtracted, so the answer
    stays a lower bound of the true distance. libccd is no fallback (3.7 mm low on those meshes,
    0.12 m low on box pairs). A 0.0 that survives every nudge is reported."""
    dist = mujoco.mj_geomDistance(m, d, g1, g2, distmax, fromto)
    if dist != 0.0:
        return dist
    saved = d.geom_xpos[g1].copy()
    try:
        for nudge in _NUDGES_M:
            d.geom_xpos[g1] = saved + np.asarray(nudge)
            dist = mujoco.mj_geomDistance(m, d, g1, g2, distmax, fromto)
            if dist != 0.0:
                return dist - float(np.linalg.norm(nudge))
        return 0.0
    finally:
        d.geom_xpos[g1] = saved


@dataclass
class SceneGeoms:
    """Geom ids by role, resolved once per compiled model."""

    robot_geoms: np.ndarray  # moving robot geoms (arm links after the base, gripper, peg)
    robot_link: dict[int, int]  # geom id -> link index (0 = base, 1.. one per joint, then the
    # gripper and peg as one rigid link)
    env_geoms: np.ndarray  # table + mount
    obstacle_geoms: dict[int, list[int]]  # obstacle body id -> its geoms
    target_geoms: set[int]
    self_pairs: list[tuple[int, int]]
    names: list[str]
    _pair_cache: dict = field(default_factory=dict, repr=False)
    _kinds: np.ndarray | None = field(default=None, repr=False)

    @staticmethod
    def from_model(
        m: mujoco.MjModel, arm: task_model.Arm, obstacle_bodies: list[str], target_body: str
    ) -> SceneGeoms:
        def name(obj, i):
            return mujoco.mj_id2name(m, obj, i) or f"#{i}"

        names = [name(mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(m.ngeom)]
        body_names = [name(mujoco.mjtObj.mjOBJ_BODY, b) for b in range(m.nbody)]
        arm_bodies = {b: i for i, b in enumerate(arm.body_names())}
        gripper_link = len(arm_bodies)
        # a robot body without a joint of its own (a camera mount, a cover) is part of the link
        # it hangs from
        for b in range(m.nbody):
            up = b
            while up > 0 and body_names[up] not in arm_bodies:
                up = int(m.body_parentid[up])
            if body_names[b].startswith(task_model.ROBOT_PREFIX) and up > 0:
                arm_bodies.setdefault(body_names[b], arm_bodies[body_names[up]])
        obstacle_ids = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in obstacle_bodies}
        target_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, target_body)
        robot_link: dict[int, int] = {}
        env: list[int] = []
        obstacles: dict[int, list[int]] = {b: [] for b in obstacle_ids}
        target: set[int] = set()
        for g in range(m.ngeom):
            if m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0:
                continue  # visual only
            b = int(m.geom_bodyid[g])
            bname = body_names[b]
            if bname in arm_bodies:
                robot_link[g] = arm_bodies[bname]
            elif bname.startswith(task_model.GRIPPER_PREFIX):
                robot_link[g] = gripper_link
            elif b in obstacle_ids:
                obstacles[b].append(g)
            elif b == target_id:
                target.add(g)
            elif names[g] == "table_collision" or bname.startswith("fixed_mount"):
                env.append(g)
        moving = np.array(sorted(g for g, link in robot_link.items() if link > 0))
        # MuJoCo's <exclude>s (the arm's contacts by construction) are no pair to measure
        excluded = {int(x) for x in m.exclude_signature[: m.nexclude]}

        def excluded_pair(a: int, b: int) -> bool:
            b1, b2 = int(m.geom_bodyid[a]), int(m.geom_bodyid[b])
            return (b1 << 16) + b2 in excluded or (b2 << 16) + b1 in excluded

        self_pairs = [
            (a, b)
            for a in sorted(robot_link)
            for b in sorted(robot_link)
            if a < b and abs(robot_link[a] - robot_link[b]) >= 2 and not excluded_pair(a, b)
        ]
        return SceneGeoms(moving, robot_link, np.array(env), obstacles, target, self_pairs, names)

    def visible_obstacle_geoms(self, m: mujoco.MjModel) -> list[int]:
        out: list[int] = []
        for b, geoms in self.obstacle_geoms.items():
            if m.body_pos[b][2] > -1.0:  # parked obstacles sit at z = -5
                out.extend(geoms)
        return out

    def classify(self, g1: int, g2: int) -> str | None:
        """'env', 'obstacle' or 'self' when a contact between g1 and g2 is a collision."""
        r1, r2 = g1 in self.robot_link, g2 in self.robot_link
        if r1 and r2:
            l1, l2 = self.robot_link[g1], self.robot_link[g2]
            return "self" if abs(l1 - l2) >= 2 else None
        if not (r1 or r2):
            return None
        robot, other = (g1, g2) if r1 else (g2, g1)
        if self.robot_link[robot] == 0 and other in set(self.env_geoms.tolist()):
            return None  # the fixed base sits on its mount
        if other in self.target_geoms:
            return None  # touching the target is allowed
        if any(other in gs for gs in self.obstacle_geoms.values()):
            return "obstacle"
        if other in set(self.env_geoms.tolist()):
            return "env"
        return None

    def min_distance(self, m, d, distmax: float = 0.5) -> tuple[float, str]:
        """Min signed distance (negative = penetration) robot vs environment, obstacles and
        non-adjacent self pairs, and the pair's names. A broad phase bounds every pair from
        below at once (centre gap minus both bounding spheres); exact distances are asked in
        the order of that bound until it passes the best one found, so far pairs cost nothing.
        The answer is the minimum over all pairs."""
        a, b = self._pairs(m)
        bound = (
            np.linalg.norm(d.geom_xpos[a] - d.geom_xpos[b], axis=1)
            - m.geom_rbound[a]
            - m.geom_rbound[b]
        )
        best, best_i = distmax, -1
        fromto = np.zeros(6)
        for i in np.argsort(bound, kind="stable"):
            if bound[i] > best:
                break
            dist = geom_distance(m, d, int(a[i]), int(b[i]), best, fromto)
            if dist < best:  # a pair farther than `best` answers `best` itself
                best, best_i = dist, int(i)
        if best_i < 0:
            return float(best), ""
        return float(best), f"{self.names[a[best_i]]}|{self.names[b[best_i]]}"

    def _pairs(self, m) -> tuple[np.ndarray, np.ndarray]:
        """The measured pairs as two index arrays (kept while the visible obstacles stay)."""
        others = tuple(self.env_geoms.tolist()) + tuple(self.visible_obstacle_geoms(m))
        cached = self._pair_cache.get(others)
        if cached is None:
            pairs = [(int(r), o) for r in self.robot_geoms for o in others] + self.self_pairs
            arr = np.array(pairs, dtype=int).reshape(-1, 2)
            cached = self._pair_cache[others] = (arr[:, 0].copy(), arr[:, 1].copy())
        return cached

    def kind_table(self, ngeom: int) -> np.ndarray:
        """`classify` for every geom pair at once: 0 (not a collision) or the index of its kind
        in `KINDS`."""
        if self._kinds is None:
            table = np.zeros((ngeom, ngeom), dtype=np.int8)
            for g1 in self.robot_link:
                for g2 in range(ngeom):
                    kind = self.classify(g1, g2)
                    if kind is not None:
                        table[g1, g2] = table[g2, g1] = KINDS.index(kind)
            self._kinds = table
        return self._kinds


@dataclass
class CollisionMonitor:
    """Scans MuJoCo contacts at every physics substep; remembers the first collision and how
    fast the arm moved then (its fastest joint, over the qvel entries `arm_qvel_idx`): a
    shield's guarantee is that any contact happens with the arm at rest."""

    geoms: SceneGeoms
    arm_qvel_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    collided: bool = False
    first_pair: str = ""
    first_kind: str = ""
    first_time_s: float = float("nan")
    first_arm_speed_rad_s: float = float("nan")
    substeps: int = 0
    contact_substeps: int = 0
    _t0: float = field(default=0.0, repr=False)

    def reset(self) -> None:
        self.collided = False
        self.first_pair = self.first_kind = ""
        self.first_time_s = self.first_arm_speed_rad_s = float("nan")
        self.substeps = self.contact_substeps = 0
        self._t0 = -1.0

    def record_substep(self, m, d, time_s: float) -> None:
        if self._t0 < 0:
            self._t0 = time_s
        self.substeps += 1
        n = d.ncon
        if n == 0:
            return
        contact = d.contact
        g1, g2 = contact.geom1[:n], contact.geom2[:n]
        # touching (not only within margin) and a collision by `SceneGeoms.classify`
        kinds = np.where(contact.dist[:n] <= 0, self.geoms.kind_table(m.ngeom)[g1, g2], 0)
        hits = np.flatnonzero(kinds)
        if hits.size == 0:
            return
        self.contact_substeps += 1
        if not self.collided:
            i = int(hits[0])
            self.collided = True
            self.first_kind = KINDS[kinds[i]]
            self.first_pair = f"{self.geoms.names[g1[i]]}|{self.geoms.names[g2[i]]}"
            self.first_time_s = time_s - self._t0
            speeds = np.abs(d.qvel[self.arm_qvel_idx])
            self.first_arm_speed_rad_s = float(speeds.max()) if speeds.size else float("nan")
