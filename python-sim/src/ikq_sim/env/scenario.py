"""Scenario files: the robot, the target, zero or more obstacles, the initial state and its
noise.

An obstacle is a box (`kind = "box"`, the default: `center_m`, `half_extents_m`, `quat_wxyz`) or
a capsule (`kind = "capsule"`: the segment `a_m`–`b_m` swept by a ball of `radius_m`, a forearm
or a hand); `appear_at_step` says when it appears.

`robot` names the arm (`ikq_sim.task_model.ARMS`: "kinova3", the default, or "panda"); the start
pose defaults to that arm's.

Two seeded sources of variation per episode: the arm's start (`initial.noise_rad`, uniform per
joint) and where each obstacle stands (`obstacles[].xy_jitter_m = [jx, jy]`: its centre moves by
U(-jx, jx), U(-jy, jy) on the table, as a block put down by hand would; default 0).

Shipped scenarios are package data, loaded by name (`middle`); any other file loads by path.
World frame, metres, radians. Errors name the offending field.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import ClassVar

from ikq_sim import task_model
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
)


class ScenarioError(ValueError):
    """A scenario file is missing, unreadable or has an invalid field."""


@dataclass(frozen=True)
class Box:
    id: str
    center_m: tuple[float, float, float]
    half_extents_m: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    appear_at_step: int = 0
    xy_jitter_m: tuple[float, float] = (0.0, 0.0)  # obstacles only: placement spread per episode
    kind: ClassVar[str] = "box"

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
class Capsule:
    """The segment a–b swept by a ball of `radius_m` (MuJoCo's capsule along its body's z)."""

    id: str
    a_m: tuple[float, float, float]
    b_m: tuple[float, float, float]
    radius_m: float
    appear_at_step: int = 0
    xy_jitter_m: tuple[float, float] = (0.0, 0.0)
    kind: ClassVar[str] = "capsule"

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
        return task_model.arm(self.robot)


def _vec(table: dict, key: str, n: int, where: str, positive: bool = False) -> tuple[float, ...]:
    if key not in table:
        raise ScenarioError(f"{where}.{key}: missing (expected {n} numbers)")
    v = table[key]
    if not isinstance(v, list) or len(v) != n:
        raise ScenarioError(f"{where}.{key}: expected a list of {n} numbers, got {v!r}")
    out = []
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise ScenarioError(f"{where}.{key}[{i}]: expected a finite number, got {x!r}")
        if positive and x <= 0:
            raise ScenarioError(f"{where}.{key}[{i}]: must be > 0, got {x!r}")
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


def _box(table: dict, where: str, default_id: str, obstacle: bool = True) -> Box:
    if not isinstance(table, dict):
        raise ScenarioError(f"{where}: expected a table")
    allowed = {"id", "center_m", "half_extents_m", "quat_wxyz", "appear_at_step"}
    if obstacle:
        allowed |= {"xy_jitter_m", "kind"}
    _check_keys(table, allowed, where)
    box_id = _identifier(table, where, default_id)
    quat = (1.0, 0.0, 0.0, 0.0)
    if "quat_wxyz" in table:
        quat = _vec(table, "quat_wxyz", 4, where)
        norm = math.sqrt(sum(q * q for q in quat))
        if abs(norm - 1.0) > 1e-6:
            raise ScenarioError(f"{where}.quat_wxyz: must be a unit quaternion, norm is {norm:.6g}")
    step, jitter = _appearance(table, where)
    return Box(
        id=box_id,
        center_m=_vec(table, "center_m", 3, where),
        half_extents_m=_vec(table, "half_extents_m", 3, where, positive=True),
        quat_wxyz=quat,
        appear_at_step=step,
        xy_jitter_m=jitter,
    )


def _capsule(table: dict, where: str, default_id: str) -> Capsule:
    allowed = {"id", "kind", "a_m", "b_m", "radius_m", "appear_at_step", "xy_jitter_m"}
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
    return Capsule(
        id=_identifier(table, where, default_id),
        a_m=a,
        b_m=b,
        radius_m=float(radius),
        appear_at_step=step,
        xy_jitter_m=jitter,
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
    if not isinstance(robot, str) or robot not in task_model.ARMS:
        shown = repr(robot) if len(repr(robot)) <= 40 else repr(robot)[:40] + "..."
        raise ScenarioError(f"robot: expected one of {sorted(task_model.ARMS)}, got {shown}")
    arm = task_model.arm(robot)
    if "target" not in doc:
        raise ScenarioError("target: missing table [target]")
    target = _box(doc["target"], "target", "target", obstacle=False)
    raw_obstacles = doc.get("obstacles", [])
    if not isinstance(raw_obstacles, list):
        raise ScenarioError("obstacles: expected an array of tables [[obstacles]]")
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
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon <= 0:
        raise ScenarioError(f"episode.horizon_steps: expected an integer > 0, got {horizon!r}")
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

    lines = [f'name = "{scenario.name}"', f'robot = "{scenario.robot}"', "", "[target]"]
    lines += box(scenario.target)
    for o in scenario.obstacles:
        lines += ["", "[[obstacles]]", *obstacle(o), f"xy_jitter_m = {vec(o.xy_jitter_m)}"]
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
