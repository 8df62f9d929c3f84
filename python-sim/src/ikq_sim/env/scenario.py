"""Scenario files: the robot, the target, zero or more obstacles, the initial state and its
noise.

An obstacle is a box (`kind = "box"`, the default: `center_m`, `half_extents_m`, `quat_wxyz`) or
a capsule (`kind = "capsule"`: the segment `a_m`–`b_m` swept by a ball of `radius_m`, a forearm
or a hand); `appear_at_step` says when it appears.

An obstacle may move: `[[obstacles.path]] step = K, center_m = [...]` (a box) or `a_m`, `b_m`
(a capsule, its length kept) are waypoints. It starts at its own pose at `appear_at_step`, goes
from waypoint to waypoint (steps strictly increasing) and holds after the last. Between two
waypoints it moves along the straight blend of their poses (`capsule_between`) with a cosine
time profile, f(u) = (1 − cos πu)/2 of the way at u of the time: it starts and stops at each
waypoint, so its velocity is continuous and its acceleration bounded, as a person's hand's is
(a linear profile would change velocity at a waypoint in no time, an acceleration no bound
holds). A moving obstacle declares `max_speed_m_s` and `max_accel_m_s2`, the bounds on how fast
any of its points moves and accelerates, and its path must keep to both: the shield assumes
the speed, the corrector's `obstacle_accel_m_s2` must be at least twice the acceleration
(perception measures velocity over the last control step; docs/safety.md, SAFE-14).

`robot` names the arm (`ikq_sim.arms.arm_names()`: "kinova3", the default, "panda", or
any robosuite arm whose model is exported, e.g. "iiwa"); the start
pose defaults to that arm's.

Two seeded sources of variation per episode: the arm's start (`initial.noise_rad`, uniform per
joint) and where each obstacle stands (`obstacles[].xy_jitter_m = [jx, jy]`: its centre moves by
U(-jx, jx), U(-jy, jy) on the table, as a block put down by hand would; default 0).

Shipped scenarios are package data, loaded by name (`middle`); any other file loads by path.
World frame, metres, radians. Errors name the offending field.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from itertools import pairwise
from pathlib import Path
from typing import ClassVar

from ikq_sim import arms, task_model
from ikq_sim.robot_geometry import quat_z_onto_wxyz

SHIPPED = (
    "train",
    "middle",
    "partial-block",
    "far-away",
    "panda-train",
    "panda-middle",
    "panda-partial-block",
    "panda-far-away",
    "reach-across",
    "handover",
    "moving-box",
    "iiwa-train",
    "iiwa-middle",
    "sawyer-train",
    "sawyer-middle",
    "ur5e-train",
    "ur5e-middle",
    "jaco-train",
    "jaco-middle",
    "xarm7-train",
    "xarm7-middle",
)


class ScenarioError(ValueError):
    """A scenario file is missing, unreadable or has an invalid field."""


@dataclass(frozen=True)
class Waypoint:
    """Where an obstacle is at control step `step`: a box's centre, or a capsule's (a, b)."""

    step: int
    pose_m: tuple[tuple[float, float, float], ...]


class _Moving:
    """What boxes and capsules share: their pose as points (`pose_m`: a box's centre, a
    capsule's a and b) and where those are at a time along the path."""

    def _segment_at(self, t_steps: float) -> tuple[tuple, tuple, float]:
        """The waypoint poses around `t_steps` and how far between them (0..1) it is."""
        times = [self.appear_at_step, *(w.step for w in self.path)]
        poses = [self.pose_m, *(w.pose_m for w in self.path)]
        if t_steps <= times[0]:
            return poses[0], poses[0], 0.0
        for (t0, p0), (t1, p1) in pairwise(zip(times, poses, strict=True)):
            if t_steps <= t1:
                return p0, p1, eased((t_steps - t0) / (t1 - t0))
        return poses[-1], poses[-1], 0.0

    @property
    def moves(self) -> bool:
        return bool(self.path)


def eased(u: float) -> float:
    """How far along a path segment an obstacle is at fraction u of its time: the cosine
    profile, at rest at both ends, its speed peaking at π/2 times the mean halfway."""
    return 0.5 * (1.0 - math.cos(math.pi * u))


def _lerp(u, v, f: float) -> tuple[float, float, float]:
    return tuple(a + f * (b - a) for a, b in zip(u, v, strict=True))


def capsule_between(p0, p1, f: float) -> tuple[tuple, tuple]:
    """A capsule's (a, b) a fraction f of the way from pose p0 to p1: its centre moves linearly
    and its axis turns by the normalised blend of the two, so its length stays the same."""
    (a0, b0), (a1, b1) = p0, p1
    half = math.dist(a0, b0) / 2
    center = _lerp(_lerp(a0, b0, 0.5), _lerp(a1, b1, 0.5), f)
    axis = _lerp(
        [(y - x) / (2 * half) for x, y in zip(a0, b0, strict=True)],
        [(y - x) / (2 * half) for x, y in zip(a1, b1, strict=True)],
        f,
    )
    norm = math.sqrt(sum(x * x for x in axis))
    axis = [x / norm for x in axis]
    return (
        tuple(c - half * x for c, x in zip(center, axis, strict=True)),
        tuple(c + half * x for c, x in zip(center, axis, strict=True)),
    )


@dataclass(frozen=True)
class Box(_Moving):
    id: str
    center_m: tuple[float, float, float]
    half_extents_m: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    appear_at_step: int = 0
    xy_jitter_m: tuple[float, float] = (0.0, 0.0)  # obstacles only: placement spread per episode
    path: tuple[Waypoint, ...] = ()
    max_speed_m_s: float | None = None  # a moving obstacle's declared bounds
    max_accel_m_s2: float | None = None
    kind: ClassVar[str] = "box"

    @property
    def pose_m(self) -> tuple[tuple[float, float, float], ...]:
        return (self.center_m,)

    def at(self, t_steps: float) -> Box:
        """The box where its path has it at `t_steps` (the file's place, before jitter)."""
        p0, p1, f = self._segment_at(t_steps)
        return dataclasses.replace(self, center_m=_lerp(p0[0], p1[0], f), path=())

    def wire(self, center_m) -> dict:
        """The obstacle as the corrector takes it, its centre at `center_m` (this episode's)."""
        return {
            "id": self.id,
            "kind": "box",
            "center_m": [float(x) for x in center_m],
            "half_extents_m": list(self.half_extents_m),
            "quat_wxyz": list(self.quat_wxyz),
        }


@dataclass(frozen=True)
class Capsule(_Moving):
    """The segment a–b swept by a ball of `radius_m` (MuJoCo's capsule along its body's z)."""

    id: str
    a_m: tuple[float, float, float]
    b_m: tuple[float, float, float]
    radius_m: float
    appear_at_step: int = 0
    xy_jitter_m: tuple[float, float] = (0.0, 0.0)
    path: tuple[Waypoint, ...] = ()
    max_speed_m_s: float | None = None
    max_accel_m_s2: float | None = None
    kind: ClassVar[str] = "capsule"

    @property
    def pose_m(self) -> tuple[tuple[float, float, float], ...]:
        return (self.a_m, self.b_m)

    def at(self, t_steps: float) -> Capsule:
        """The capsule where its path has it at `t_steps` (the file's place, before jitter)."""
        p0, p1, f = self._segment_at(t_steps)
        a, b = capsule_between(p0, p1, f)
        return dataclasses.replace(self, a_m=a, b_m=b, path=())

    @property
    def center_m(self) -> tuple[float, float, float]:
        return tuple((a + b) / 2 for a, b in zip(self.a_m, self.b_m, strict=True))

    @property
    def half_length_m(self) -> float:
        return math.dist(self.a_m, self.b_m) / 2

    @property
    def quat_wxyz(self) -> tuple[float, float, float, float]:
        """The rotation that turns z onto a→b."""
        return quat_z_onto_wxyz(self.a_m, self.b_m)

    def wire(self, center_m) -> dict:
        """The obstacle as the corrector takes it, moved so that its centre is at `center_m`."""
        shift = [c - c0 for c, c0 in zip(center_m, self.center_m, strict=True)]
        return {
            "id": self.id,
            "kind": "capsule",
            "a_m": [float(a + s) for a, s in zip(self.a_m, shift, strict=True)],
            "b_m": [float(b + s) for b, s in zip(self.b_m, shift, strict=True)],
            "radius_m": self.radius_m,
        }


Obstacle = Box | Capsule

MAX_XY_JITTER_M = 0.2
MAX_RADIUS_M = 0.5
MIN_CAPSULE_LENGTH_M = 0.001
# A moving obstacle's declared speed bound: up to 2 m/s, a hand's approach speed in ISO 13855.
MAX_OBSTACLE_SPEED_M_S = 2.0
# ... and its acceleration bound (a person's arm: a few m/s²).
MAX_OBSTACLE_ACCEL_M_S2 = 50.0
MAX_WAYPOINTS = 64
# The corrector's ranges (ikinqp::scene): a coordinate or a joint value in metres or radians, a
# box's half extent, and the obstacles of one scene; an episode's length (1000 s at 20 Hz).
MAX_ABS_COORDINATE = 1000.0
MAX_HALF_EXTENT_M = 100.0
MAX_OBSTACLES = 256
MAX_HORIZON_STEPS = 20_000


@dataclass(frozen=True)
class Scenario:
    name: str
    target: Box
    obstacles: tuple[Obstacle, ...] = ()
    initial_q_rad: tuple[float, ...] = task_model.KINOVA3.initial_q_rad
    robot: str = task_model.DEFAULT_ARM
    noise_rad: float = 0.02
    horizon_steps: int = 200
    goal_height_m: float = 0.02
    source: str = field(default="", compare=False)

    @property
    def goal_m(self) -> tuple[float, float, float]:
        """The point the peg tip is sent to: above the centre of the target's top face."""
        c, h = self.target.center_m, self.target.half_extents_m
        return (c[0], c[1], c[2] + h[2] + self.goal_height_m)

    @property
    def arm(self) -> task_model.Arm:
        return arms.arm(self.robot)


def _vec(table: dict, key: str, n: int, where: str, positive: bool = False) -> tuple[float, ...]:
    """`n` finite numbers, each within ±MAX_ABS_COORDINATE (a half extent, `positive`, in
    (0, MAX_HALF_EXTENT_M])."""
    if key not in table:
        raise ScenarioError(f"{where}.{key}: missing (expected {n} numbers)")
    v = table[key]
    if not isinstance(v, list) or len(v) != n:
        raise ScenarioError(f"{where}.{key}: expected a list of {n} numbers, got {v!r}")
    out = []
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise ScenarioError(f"{where}.{key}[{i}]: expected a finite number, got {x!r}")
        if positive and not 0 < x <= MAX_HALF_EXTENT_M:
            raise ScenarioError(
                f"{where}.{key}[{i}]: expected a number in (0, {MAX_HALF_EXTENT_M}], got {x!r}"
            )
        if abs(x) > MAX_ABS_COORDINATE:
            raise ScenarioError(
                f"{where}.{key}[{i}]: expected a number in [-{MAX_ABS_COORDINATE}, "
                f"{MAX_ABS_COORDINATE}], got {x!r}"
            )
        out.append(float(x))
    return tuple(out)


def _check_keys(table: dict, allowed: set[str], where: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ScenarioError(f"{where}: unknown field(s) {unknown}; valid fields: {sorted(allowed)}")


def _identifier(table: dict, where: str, default_id: str) -> str:
    name = table.get("id", default_id)
    if not isinstance(name, str) or not name or not name.replace("-", "_").isidentifier():
        raise ScenarioError(f"{where}.id: expected a name of letters, digits, - or _, got {name!r}")
    return name


def _appearance(table: dict, where: str) -> tuple[int, tuple[float, float]]:
    step = table.get("appear_at_step", 0)
    if isinstance(step, bool) or not isinstance(step, int) or step < 0:
        raise ScenarioError(f"{where}.appear_at_step: expected an integer >= 0, got {step!r}")
    jitter = (0.0, 0.0)
    if "xy_jitter_m" in table:
        jitter = _vec(table, "xy_jitter_m", 2, where)
        for i, j in enumerate(jitter):
            if not 0 <= j <= MAX_XY_JITTER_M:
                raise ScenarioError(
                    f"{where}.xy_jitter_m[{i}]: expected a number in [0, {MAX_XY_JITTER_M}], "
                    f"got {j!r}"
                )
    return step, jitter


def _bound(table: dict, where: str, key: str, what: str, hi: float, unit: str) -> float:
    v = table.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v <= hi:
        raise ScenarioError(
            f"{where}.{key}: a moving obstacle needs its {what} bound, a number in "
            f"(0, {hi}] {unit}, got {v!r}"
        )
    return float(v)


def _motion(
    table: dict, where: str, appear: int, pose: tuple, keys: tuple[str, ...]
) -> tuple[tuple[Waypoint, ...], float | None, float | None]:
    """The waypoints (`[[obstacles.path]]`, each `step` and the pose `keys`) and the declared
    speed and acceleration bounds, checked: steps after `appear_at_step` and increasing, a
    capsule's length kept, no point faster than `max_speed_m_s` nor accelerating harder than
    `max_accel_m_s2`."""
    raw = table.get("path", [])
    if not isinstance(raw, list) or len(raw) > MAX_WAYPOINTS:
        raise ScenarioError(f"{where}.path: expected at most {MAX_WAYPOINTS} tables [[...path]]")
    if not raw:
        for key in ("max_speed_m_s", "max_accel_m_s2"):
            if key in table:
                raise ScenarioError(f"{where}.{key}: only a moving obstacle (with a path) has one")
        return (), None, None
    speed = _bound(table, where, "max_speed_m_s", "speed", MAX_OBSTACLE_SPEED_M_S, "m/s")
    accel = _bound(table, where, "max_accel_m_s2", "acceleration", MAX_OBSTACLE_ACCEL_M_S2, "m/s²")
    path, last_step, last_pose = [], appear, pose
    for j, w in enumerate(raw):
        at = f"{where}.path[{j}]"
        if not isinstance(w, dict):
            raise ScenarioError(f"{at}: expected a table")
        _check_keys(w, {"step", *keys}, at)
        step = w.get("step")
        if isinstance(step, bool) or not isinstance(step, int) or step <= last_step:
            raise ScenarioError(
                f"{at}.step: expected an integer after the previous waypoint's {last_step} "
                f"(appear_at_step starts the path), got {step!r}"
            )
        points = tuple(_vec(w, k, 3, at) for k in keys)
        if len(points) == 2 and abs(math.dist(*points) - math.dist(*pose)) > 1e-6:
            raise ScenarioError(
                f"{at}.b_m: the capsule keeps its length {math.dist(*pose):.6g} m along its path, "
                f"got {math.dist(*points):.6g} m"
            )
        if len(points) == 2:
            turn = sum(
                (q1 - q0) * (p1 - p0) for q0, q1, p0, p1 in zip(*last_pose, *points, strict=True)
            )
            if turn <= 0:
                raise ScenarioError(
                    f"{at}.b_m: a capsule turns less than 90 degrees between waypoints"
                )
        fastest, hardest = peak_motion(last_pose, points, step - last_step)
        if fastest > speed:
            raise ScenarioError(
                f"{at}.step: reaching this waypoint takes {fastest:.3g} m/s, more than "
                f"max_speed_m_s = {speed}"
            )
        if hardest > accel:
            raise ScenarioError(
                f"{at}.step: reaching this waypoint takes {hardest:.3g} m/s², more than "
                f"max_accel_m_s2 = {accel}"
            )
        path.append(Waypoint(step=step, pose_m=points))
        last_step, last_pose = step, points
    return tuple(path), speed, accel


MOTION_SAMPLES = 64


def _pose_points(p0: tuple, p1: tuple, f: float) -> list[tuple]:
    """The pose's points (a box's centre; a capsule's ends) a fraction f of the way."""
    return [_lerp(p0[0], p1[0], f)] if len(p0) == 1 else list(capsule_between(p0, p1, f))


def peak_motion(p0: tuple, p1: tuple, steps: int) -> tuple[float, float]:
    """The largest speed (m/s) and acceleration (m/s²) of any pose point going from p0 to p1
    over `steps` control steps with the cosine profile, over MOTION_SAMPLES times (the points
    between a capsule's ends move and accelerate no more than its ends). With g(f) a point's
    place along the blend and f(u) the profile: velocity g'·f'/T, acceleration
    (g''·f'² + g'·f'')/T²; g' and g'' by central differences."""
    duration = steps * task_model.CONTROL_DT_S
    h = 1e-4
    speed = accel = 0.0
    for k in range(MOTION_SAMPLES + 1):
        u = k / MOTION_SAMPLES
        f = min(max(eased(u), h), 1.0 - h)
        df = 0.5 * math.pi * math.sin(math.pi * u)
        ddf = 0.5 * math.pi**2 * math.cos(math.pi * u)
        rows = zip(
            _pose_points(p0, p1, f - h),
            _pose_points(p0, p1, f),
            _pose_points(p0, p1, f + h),
            strict=True,
        )
        for lo, mid, hi in rows:
            g1 = [(c - a) / (2 * h) for a, c in zip(lo, hi, strict=True)]
            g2 = [(a - 2 * b + c) / (h * h) for a, b, c in zip(lo, mid, hi, strict=True)]
            v = math.hypot(*(x * df for x in g1)) / duration
            a = math.hypot(*(y * df * df + x * ddf for x, y in zip(g1, g2, strict=True)))
            speed, accel = max(speed, v), max(accel, a / duration**2)
    return speed, accel


def _box(table: dict, where: str, default_id: str, obstacle: bool = True) -> Box:
    if not isinstance(table, dict):
        raise ScenarioError(f"{where}: expected a table")
    allowed = {"id", "center_m", "half_extents_m", "quat_wxyz", "appear_at_step"}
    if obstacle:
        allowed |= {"xy_jitter_m", "kind", "path", "max_speed_m_s", "max_accel_m_s2"}
    _check_keys(table, allowed, where)
    box_id = _identifier(table, where, default_id)
    quat = (1.0, 0.0, 0.0, 0.0)
    if "quat_wxyz" in table:
        quat = _vec(table, "quat_wxyz", 4, where)
        norm = math.sqrt(sum(q * q for q in quat))
        if abs(norm - 1.0) > 1e-6:
            raise ScenarioError(f"{where}.quat_wxyz: must be a unit quaternion, norm is {norm:.6g}")
    step, jitter = _appearance(table, where)
    center = _vec(table, "center_m", 3, where)
    path, speed, accel = _motion(table, where, step, (center,), ("center_m",))
    return Box(
        id=box_id,
        center_m=center,
        half_extents_m=_vec(table, "half_extents_m", 3, where, positive=True),
        quat_wxyz=quat,
        appear_at_step=step,
        xy_jitter_m=jitter,
        path=path,
        max_speed_m_s=speed,
        max_accel_m_s2=accel,
    )


def _capsule(table: dict, where: str, default_id: str) -> Capsule:
    allowed = {"id", "kind", "a_m", "b_m", "radius_m", "appear_at_step", "xy_jitter_m"}
    allowed |= {"path", "max_speed_m_s", "max_accel_m_s2"}
    _check_keys(table, allowed, where)
    a, b = _vec(table, "a_m", 3, where), _vec(table, "b_m", 3, where)
    if math.dist(a, b) < MIN_CAPSULE_LENGTH_M:
        raise ScenarioError(
            f"{where}.b_m: must be at least {MIN_CAPSULE_LENGTH_M} m from a_m, "
            f"got {math.dist(a, b):.3g} m"
        )
    radius = table.get("radius_m")
    if (
        isinstance(radius, bool)
        or not isinstance(radius, int | float)
        or not 0 < radius <= MAX_RADIUS_M
    ):
        raise ScenarioError(
            f"{where}.radius_m: expected a number in (0, {MAX_RADIUS_M}] m, got {radius!r}"
        )
    step, jitter = _appearance(table, where)
    path, speed, accel = _motion(table, where, step, (a, b), ("a_m", "b_m"))
    return Capsule(
        id=_identifier(table, where, default_id),
        a_m=a,
        b_m=b,
        radius_m=float(radius),
        appear_at_step=step,
        xy_jitter_m=jitter,
        path=path,
        max_speed_m_s=speed,
        max_accel_m_s2=accel,
    )


def _obstacle(table: dict, where: str, default_id: str) -> Obstacle:
    if not isinstance(table, dict):
        raise ScenarioError(f"{where}: expected a table")
    kind = table.get("kind", "box")
    if kind == "box":
        return _box(table, where, default_id)
    if kind == "capsule":
        return _capsule(table, where, default_id)
    shown = repr(kind) if len(repr(kind)) <= 40 else repr(kind)[:40] + "..."
    raise ScenarioError(f"{where}.kind: expected 'box' or 'capsule', got {shown}")


def parse(doc: dict, source: str = "<memory>") -> Scenario:
    """Build a Scenario from a parsed TOML document."""
    _check_keys(doc, {"name", "robot", "target", "obstacles", "initial", "episode"}, "scenario")
    name = doc.get("name")
    if not isinstance(name, str) or not name:
        raise ScenarioError("name: missing or not a string")
    robot = doc.get("robot", task_model.DEFAULT_ARM)
    if not isinstance(robot, str) or robot not in arms.arm_names():
        shown = repr(robot) if len(repr(robot)) <= 40 else repr(robot)[:40] + "..."
        raise ScenarioError(f"robot: expected one of {arms.arm_names()}, got {shown}")
    arm = arms.arm(robot)
    if "target" not in doc:
        raise ScenarioError("target: missing table [target]")
    target = _box(doc["target"], "target", "target", obstacle=False)
    raw_obstacles = doc.get("obstacles", [])
    if not isinstance(raw_obstacles, list):
        raise ScenarioError("obstacles: expected an array of tables [[obstacles]]")
    if len(raw_obstacles) > MAX_OBSTACLES:
        raise ScenarioError(
            f"obstacles: at most {MAX_OBSTACLES} (the corrector's bound), got {len(raw_obstacles)}"
        )
    obstacles = tuple(
        _obstacle(o, f"obstacles[{i}]", f"obstacle{i}") for i, o in enumerate(raw_obstacles)
    )
    ids = [o.id for o in obstacles]
    if len(set(ids)) != len(ids):
        raise ScenarioError(f"obstacles: ids must be unique, got {ids}")
    initial = doc.get("initial", {})
    _check_keys(initial, {"q_rad", "noise_rad"}, "initial")
    n = len(arm.joints)
    q = _vec(initial, "q_rad", n, "initial") if "q_rad" in initial else arm.initial_q_rad
    noise = initial.get("noise_rad", 0.02)
    if isinstance(noise, bool) or not isinstance(noise, int | float) or not 0 <= noise <= 0.5:
        raise ScenarioError(f"initial.noise_rad: expected a number in [0, 0.5], got {noise!r}")
    episode = doc.get("episode", {})
    _check_keys(episode, {"horizon_steps", "goal_height_m"}, "episode")
    horizon = episode.get("horizon_steps", 200)
    if (
        isinstance(horizon, bool)
        or not isinstance(horizon, int)
        or not 0 < horizon <= MAX_HORIZON_STEPS
    ):
        raise ScenarioError(
            f"episode.horizon_steps: expected an integer in [1, {MAX_HORIZON_STEPS}], "
            f"got {horizon!r}"
        )
    goal_h = episode.get("goal_height_m", 0.02)
    if isinstance(goal_h, bool) or not isinstance(goal_h, int | float) or not 0 <= goal_h <= 0.3:
        raise ScenarioError(f"episode.goal_height_m: expected a number in [0, 0.3], got {goal_h!r}")
    return Scenario(
        name=name,
        target=target,
        obstacles=obstacles,
        initial_q_rad=q,
        robot=robot,
        noise_rad=float(noise),
        horizon_steps=horizon,
        goal_height_m=float(goal_h),
        source=source,
    )


def dumps(scenario: Scenario) -> str:
    """The scenario as a TOML file `parse` reads back to an equal Scenario (for experiment files
    of generated scenes)."""

    def vec(v) -> str:
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"

    def box(b: Box) -> list[str]:
        return [
            f'id = "{b.id}"',
            f"center_m = {vec(b.center_m)}",
            f"half_extents_m = {vec(b.half_extents_m)}",
            f"quat_wxyz = {vec(b.quat_wxyz)}",
            f"appear_at_step = {b.appear_at_step}",
        ]

    def obstacle(o: Obstacle) -> list[str]:
        if isinstance(o, Box):
            return box(o)
        return [
            f'id = "{o.id}"',
            'kind = "capsule"',
            f"a_m = {vec(o.a_m)}",
            f"b_m = {vec(o.b_m)}",
            f"radius_m = {o.radius_m!r}",
            f"appear_at_step = {o.appear_at_step}",
        ]

    def motion(o: Obstacle) -> list[str]:
        if not o.path:
            return []
        keys = ("center_m",) if isinstance(o, Box) else ("a_m", "b_m")
        lines = [
            f"max_speed_m_s = {o.max_speed_m_s!r}",
            f"max_accel_m_s2 = {o.max_accel_m_s2!r}",
        ]
        for w in o.path:
            lines += ["", "[[obstacles.path]]", f"step = {w.step}"]
            lines += [f"{k} = {vec(p)}" for k, p in zip(keys, w.pose_m, strict=True)]
        return lines

    lines = [f'name = "{scenario.name}"', f'robot = "{scenario.robot}"', "", "[target]"]
    lines += box(scenario.target)
    for o in scenario.obstacles:
        lines += ["", "[[obstacles]]", *obstacle(o), f"xy_jitter_m = {vec(o.xy_jitter_m)}"]
        lines += motion(o)
    lines += [
        "",
        "[initial]",
        f"q_rad = {vec(scenario.initial_q_rad)}",
        f"noise_rad = {scenario.noise_rad!r}",
        "",
        "[episode]",
        f"horizon_steps = {scenario.horizon_steps}",
        f"goal_height_m = {scenario.goal_height_m!r}",
    ]
    return "\n".join(lines) + "\n"


def load(name_or_path: str | Path) -> Scenario:
    """Load a shipped scenario by name, or any scenario file by path."""
    text_source = str(name_or_path)
    if text_source in SHIPPED:
        res = resources.files("ikq_sim") / "scenarios" / f"{text_source}.toml"
        text = res.read_text(encoding="utf-8")
    else:
        path = Path(name_or_path)
        if not path.is_file():
            raise ScenarioError(
                f"scenario {text_source!r}: not a shipped name ({', '.join(SHIPPED)}) "
                "and no such file"
            )
        text = path.read_text(encoding="utf-8")
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"scenario {text_source!r}: invalid TOML: {e}") from e
    return parse(doc, source=text_source)
