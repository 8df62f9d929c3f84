"""iKinQP in-process: correct a policy's proposed joint target so every point of the returned
trajectory stays a buffer away from the table, the obstacles and the arm itself, inside joint
limits, each point certified by exact distances. The Rust library behind `ikq-corrector`,
without a process or a network in between.

    import ikinqp
    c = ikinqp.Corrector()                       # the shipped Kinova3 task model
    out = c.correct(q0, qd0, q1, obstacles=[{"id": "red", "center_m": [-0.2, 0.06, 0.9],
                                             "half_extents_m": [0.04, 0.04, 0.06]}])
    out.status, out.q_rad[1], out.setpoint_rad[1], out.min_distance_m

Errors are `ValueError`s that name the field and its range (`invalid q0_rad[3]: must be
finite`). `correct_json` speaks exactly `ikq-corrector solve`'s JSON (docs/corrector.md).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ikinqp import _core

__all__ = ["Correction", "Corrector", "Detour", "PoseResidual", "Scene", "ShieldDecision"]


# The fields of `Corrector.fk` that are points or quaternions (arrays there, lists in JSON).
_FK_ARRAYS = ("position_m", "quat_wxyz", "a_m", "b_m")


class PoseResidual(NamedTuple):
    """How far a pose proposal's motion ends from its target (`Correction.pose_error`)."""

    position_m: float
    orientation_rad: float
    reached: bool  # both within pose_tolerance_m and pose_tolerance_rad


class Correction:
    """A corrected trajectory: m points (point 0 is the start), each with its certificate.

    The arrays are views of one buffer, made when first read (making them all was most of a
    call's cost): `t_s` (m,), `q_rad`, `qd_rad_s`, `setpoint_rad` (m, dof: joint positions,
    velocities, what to command for the step ending at each point), `point_min_distance_m` (m,
    each point's exact clearance) and `drift_m_per_rad` (dof,: the tube, how far any shape
    moves per rad of each joint)."""

    __slots__ = (
        "status",
        "target",
        "min_distance_m",
        "closest_pair",
        "stopped_by",
        "corrected_steps",
        "solver_steps",
        "shrinks",
        "held_steps",
        "solve_time_us",
        "pose_error",
        "_buffer",
        "_view",
        "_m",
        "_dof",
    )

    def __init__(self, raw: tuple, dof: int):
        (
            # "ok", "truncated" (a step failed its exact check), "failsafe" or "evading" (a moving
            # obstacle made the arm give way: it retreats or holds; SAFE-14)
            self.status,
            # "policy", "last_safe", "preset_left", "preset_center", "preset_right", "retreat",
            # "hold"
            self.target,
            self._m,
            self._buffer,
            self.min_distance_m,  # over every point
            self.closest_pair,  # what set the start's clearance, e.g. "eef|red"
            # why the points end before the last step: a pair ("eef|red") or a joint limit
            # ("joint A1 upper limit"); "" when every step was certified
            self.stopped_by,
            (self.corrected_steps, self.solver_steps, self.shrinks, self.held_steps),
            self.solve_time_us,
            pose_error,
        ) = raw
        # for a pose proposal (`Corrector.correct_pose`): how far the last point's end effector
        # is from the target, and whether within pose_tolerance_m / pose_tolerance_rad
        self.pose_error = None if pose_error is None else PoseResidual(*pose_error)
        self._view = None
        self._dof = dof

    @property
    def _numbers(self) -> np.ndarray:
        """Every number, one array over the buffer (writable: a bytearray), made once."""
        if self._view is None:
            self._view = np.frombuffer(self._buffer, dtype="=f8")
        return self._view

    def _points(self, k: int) -> np.ndarray:
        """Field k (0: q_rad, 1: qd_rad_s, 2: setpoint_rad) of every point, (m, dof)."""
        m, n = self._m, self._m * self._dof
        return self._numbers[m + k * n : m + (k + 1) * n].reshape(m, self._dof)

    @property
    def t_s(self) -> np.ndarray:
        return self._numbers[: self._m]

    @property
    def q_rad(self) -> np.ndarray:
        return self._points(0)

    @property
    def qd_rad_s(self) -> np.ndarray:
        return self._points(1)

    @property
    def setpoint_rad(self) -> np.ndarray:
        return self._points(2)

    @property
    def point_min_distance_m(self) -> np.ndarray:
        start = self._m + 3 * self._m * self._dof
        return self._numbers[start : start + self._m]

    @property
    def drift_m_per_rad(self) -> np.ndarray:
        return self._numbers[2 * self._m + 3 * self._m * self._dof :]

    def __repr__(self) -> str:
        return (
            f"Correction(status={self.status!r}, target={self.target!r}, points={self._m}, "
            f"min_distance_m={self.min_distance_m!r}, closest_pair={self.closest_pair!r})"
        )


# a box {"id", "center_m": [3], "half_extents_m": [3], "quat_wxyz": [4] (optional)} or a capsule
# {"id", "kind": "capsule", "a_m": [3], "b_m": [3], "radius_m"}; one that moves also has its
# velocity (m/s): a box "velocity_m_s": [3] (its centre's), a capsule "a_velocity_m_s" and
# "b_velocity_m_s" (each end's), and may declare its bounds "max_speed_m_s" and
# "max_accel_m_s2" (else the parameters obstacle_speed_m_s and obstacle_accel_m_s2; SAFE-14)
Obstacle = Mapping[str, Any]


_IDENTITY = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Detour:
    """A planned detour (`Corrector.plan_detour`): the configurations to pass through, q0 first
    and the goal last (k, dof), or None with why not: "start_invalid" (inside the buffer),
    "goal_invalid" (inside the planner's clearance, and no configuration sampled near it with
    the tool point within 5 mm is not) or "not_found" (not within `detour_max_iterations`)."""

    waypoints: np.ndarray | None
    why: str
    iterations: int
    checks: int
    goal_moved_rad: float  # a goal inside the margin is moved to a valid one near it
    time_us: float


@dataclass(frozen=True)
class ShieldDecision:
    """What the shield lets run for the next control step (`Corrector.shield`)."""

    action: str  # "intended" (the policy's set-point) or "brake"
    setpoint_rad: np.ndarray  # what to command for the step
    verified: bool  # the plan behind it was shown to keep clear (an unverified brake is not)
    clearance_bound_m: float  # that plan's lowest clearance bound
    stop_time_s: float  # when that plan has the arm stopped (inf: not within its horizon)
    time_us: float


def _with_obstacles(call, obstacles: Iterable[Obstacle] | Scene):
    """`call(raw)` with the obstacles as the extension takes them: a prepared `Scene` as its
    checked shapes; a list with a box as (id, center_m,
    half_extents_m, quat_wxyz) and a capsule as (id, a_m, b_m, radius_m): passed as they are
    (the extension converts and checks the numbers); when that fails, once more through
    `_checked_obstacles`, which names the obstacle that is wrong (and otherwise lets the
    extension's own error through)."""
    if type(obstacles) is Scene:
        return call(obstacles._core)
    _require_obstacles(obstacles)
    if not isinstance(obstacles, list | tuple):
        obstacles = list(obstacles)
    if len(obstacles) > _core.MAX_OBSTACLES:
        most, got = _core.MAX_OBSTACLES, len(obstacles)
        raise ValueError(f"invalid scene.obstacles: at most {most} obstacles, got {got}")
    try:
        return call([_raw(o) for o in obstacles])
    except (KeyError, TypeError, ValueError, AttributeError):
        return call(_checked_obstacles(obstacles))


def _require_obstacles(obstacles) -> None:
    """A ValueError naming the field for what is not a collection of obstacles (None, a
    string, a single obstacle's dict), instead of a TypeError from deep inside."""
    if obstacles is None or isinstance(obstacles, str | bytes | Mapping):
        shown = type(obstacles).__name__
        raise ValueError(
            f"invalid obstacles: expected a list of obstacles (dicts) or a Scene, got {shown}"
        )


# every field of each kind: any other key is refused, so a field meant for the other kind (a
# velocity of a box's ends, say) is never silently dropped
_BOUNDS = ("max_speed_m_s", "max_accel_m_s2")
_FIELDS = {
    "box": frozenset(
        ("id", "kind", "center_m", "half_extents_m", "quat_wxyz", "velocity_m_s", *_BOUNDS)
    ),
    "capsule": frozenset(
        ("id", "kind", "a_m", "b_m", "radius_m", "a_velocity_m_s", "b_velocity_m_s", *_BOUNDS)
    ),
}
# (field, length) of each kind's vectors, in the extension's order after the id
_VECTORS = {
    "box": (("center_m", 3), ("half_extents_m", 3), ("quat_wxyz", 4), ("velocity_m_s", 3)),
    "capsule": (("a_m", 3), ("b_m", 3), ("a_velocity_m_s", 3), ("b_velocity_m_s", 3)),
}


def _raw(o: Obstacle) -> tuple:
    kind = o.get("kind", "box")
    if kind == "capsule":
        raw = (
            o["id"],
            o["a_m"],
            o["b_m"],
            o["radius_m"],
            o.get("a_velocity_m_s"),
            o.get("b_velocity_m_s"),
            o.get("max_speed_m_s"),
            o.get("max_accel_m_s2"),
        )
    elif kind == "box":
        raw = (
            o["id"],
            o["center_m"],
            o["half_extents_m"],
            o.get("quat_wxyz", _IDENTITY),
            o.get("velocity_m_s"),
            o.get("max_speed_m_s"),
            o.get("max_accel_m_s2"),
        )
    else:
        raise ValueError(f"kind: expected 'box' or 'capsule', got {str(kind)[:32]!r}")
    if not o.keys() <= _FIELDS[kind]:
        extra = sorted(map(str, o.keys() - _FIELDS[kind]))[0]
        raise ValueError(f"{extra[:32]}: not a field of a {kind}")
    return raw


def _floats(name: str, v, n: int) -> list[float] | None:
    if v is None:
        return None
    out = [float(x) for x in v]
    if len(out) != n:
        raise ValueError(f"{name}: expected {n} values, got {len(out)}")
    return out


def _number(name: str, v) -> float | None:
    if v is None:
        return None
    if isinstance(v, str | bytes):
        raise TypeError(f"{name}: expected a number, got {type(v).__name__}")
    return float(v)


def _checked_obstacles(obstacles: Iterable[Obstacle]) -> list[tuple]:
    out = []
    for i, o in enumerate(obstacles):
        try:
            raw = _raw(o)
            kind = "box" if len(raw) == 7 else "capsule"
            bounds = tuple(_number(n, v) for n, v in zip(_BOUNDS, raw[-2:], strict=True))
            vectors = [
                _floats(name, v, n)
                for (name, n), v in zip(_VECTORS[kind], raw[1:3] + raw[-4:-2], strict=True)
            ]
            if kind == "box":
                out.append((str(raw[0]), *vectors, *bounds))
            else:
                out.append((str(raw[0]), *vectors[:2], float(raw[3]), *vectors[2:], *bounds))
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise ValueError(
                f"invalid obstacles[{i}]: a box needs id, center_m [3], half_extents_m [3] and "
                f"optionally quat_wxyz [4] and velocity_m_s [3]; a capsule needs id, kind = "
                f"'capsule', a_m [3], b_m [3], radius_m and optionally a_velocity_m_s [3] with "
                f"b_velocity_m_s [3]; a moving one may declare max_speed_m_s and max_accel_m_s2 "
                f"({type(e).__name__}: {e})"
            ) from None
    return out


class Scene:
    """Obstacles checked once, for the corrections that share them: pass it as `obstacles` to
    `Corrector.correct` or `Corrector.clearance` in place of the list (each call then skips
    converting and checking them). Immutable: a scene that changes is a new `Scene`."""

    __slots__ = ("_core", "ids")

    def __init__(self, obstacles: Iterable[Obstacle] = ()):
        _require_obstacles(obstacles)
        obstacles = list(obstacles)
        self._core = _with_obstacles(_core.Scene, obstacles)
        self.ids = tuple(str(o["id"]) for o in obstacles)

    def __len__(self) -> int:
        return len(self.ids)

    def __repr__(self) -> str:
        return f"Scene({list(self.ids)!r})"


def _plain(name: str, v):
    """A parameter value as JSON can carry it: numpy numbers and arrays as Python's, every
    number finite (JSON has no NaN or infinity), named as the extension names a field."""
    if isinstance(v, np.ndarray):
        v = v.tolist()
    elif isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, list | tuple):
        return [_plain(f"{name}[{i}]", x) for i, x in enumerate(v)]
    if isinstance(v, float) and not math.isfinite(v):
        raise ValueError(f"invalid {name}: must be finite, got {v}")
    if v is not None and not isinstance(v, str | bool | int | float):
        kind = type(v).__name__
        raise ValueError(f"invalid {name}: expected a number, a string or a list, got {kind}")
    return v


def _overrides(params: dict) -> str | None:
    """Parameter overrides as the extension takes them (JSON), None for none; a value JSON
    cannot carry is a ValueError naming params.<field>."""
    if not params:
        return None
    return json.dumps({name: _plain(f"params.{name}", v) for name, v in params.items()})


class Controller:
    """The arm's controller as the corrector models it (`Corrector.controller`)."""

    __slots__ = ("_core",)

    def __init__(self, core):
        self._core = core

    def step(
        self,
        q: Sequence[float] | np.ndarray,
        qd: Sequence[float] | np.ndarray,
        setpoint_offset_rad: Sequence[float] | np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """From joint positions q (rad) and velocities qd (rad/s) with the set-point q + offset
        (the offset clipped to `setpoint_limit_rad`), the positions and velocities `dt_s`
        later."""
        q1, qd1 = self._core.step(q, qd, setpoint_offset_rad)
        return np.asarray(q1), np.asarray(qd1)


class Corrector:
    """The corrector for one robot model: `None` (the shipped Kinova3 task), a shipped model's
    name (`"kinova3"`, `"panda"`, `"iiwa"`, `"jaco"`, `"sawyer"`, `"ur5e"`, `"xarm7"`), or a
    model directory anywhere
    (one `*.urdf`, one `*.srdf`, one `*.scene.json` and its `*.cell.json`, as `ikq-export-model`
    writes them). `cell`: a cell file (docs/corrector.md: the fixed bodies the arm works among)
    in place of the model's own; the failsafe presets are checked against it. `tool=False`: the
    arm holds no tool; the model's tool shapes (the reach task's peg, URDF collisions named
    "tool") are left out."""

    def __init__(
        self,
        model: str | os.PathLike | None = None,
        tool: bool = True,
        cell: str | os.PathLike | None = None,
    ):
        self._core = _core.Corrector(
            None if model is None else os.fspath(model),
            bool(tool),
            None if cell is None else os.fspath(cell),
        )
        self._dof = self._core.dof

    @property
    def dof(self) -> int:
        """The arm's joint count (the model's)."""
        return self._dof

    def correct_json(self, request: str) -> str:
        """Exactly `ikq-corrector solve`'s reply to this JSON request (`solve_time_us` aside)."""
        return self._core.correct_json(request)

    def correct(
        self,
        q0: Sequence[float] | np.ndarray,
        qd0: Sequence[float] | np.ndarray,
        q1: Sequence[float] | np.ndarray,
        obstacles: Iterable[Obstacle] | Scene = (),
        q_last_safe: Sequence[float] | np.ndarray | None = None,
        **params: Any,
    ) -> Correction:
        """Correct the proposal q1 from the measured state (q0, qd0), against the fixed
        environment plus `obstacles` (a list, or a prepared `Scene`); `params` override this
        robot's defaults (`params()`)."""
        # the joint vectors go to the extension as they are (it reads lists, tuples and float64
        # arrays directly, any other sequence of numbers by conversion, and names a bad one)
        overrides = _overrides(params)
        raw = _with_obstacles(
            lambda boxes: self._core.correct(q0, qd0, q1, boxes, q_last_safe, overrides),
            obstacles,
        )
        return Correction(raw, self._dof)

    def correct_pose(
        self,
        q0: Sequence[float] | np.ndarray,
        qd0: Sequence[float] | np.ndarray,
        position_m: Sequence[float] | np.ndarray,
        rotation_rad: Sequence[float] | np.ndarray,
        obstacles: Iterable[Obstacle] | Scene = (),
        frame: str = "world",
        delta: bool = False,
        q_last_safe: Sequence[float] | np.ndarray | None = None,
        **params: Any,
    ) -> Correction:
        """Correct a proposal given as a pose of the end effector instead of a joint target:
        `position_m` (3) and `rotation_rad` (3, axis-angle) in `frame` ("world", "base": the
        arm's base, "eef": the end effector's own frame at the start, always a change); with
        `delta` a change from the start pose. The inverse kinematics is solved inside the
        corrector's QP and every point certified as `correct`'s are; `Correction.pose_error`
        says how far from the target the motion ends (a target out of reach gets the nearest
        certified motion)."""
        target = json.dumps(
            {
                "frame": str(frame),
                "delta": bool(delta),
                "position_m": _plain("eef_target.position_m", list(position_m)),
                "rotation_rad": _plain("eef_target.rotation_rad", list(rotation_rad)),
            }
        )
        overrides = _overrides(params)
        raw = _with_obstacles(
            lambda boxes: self._core.correct(q0, qd0, None, boxes, q_last_safe, overrides, target),
            obstacles,
        )
        return Correction(raw, self._dof)

    def shield(
        self,
        q0: Sequence[float] | np.ndarray,
        qd0: Sequence[float] | np.ndarray,
        setpoint: Sequence[float] | np.ndarray,
        obstacles: Iterable[Obstacle] | Scene = (),
        **params: Any,
    ) -> ShieldDecision:
        """The safety shield's decision for one control step (the SaRA idea; docs/shield.md):
        the policy's `setpoint` (within `setpoint_limit_rad` of q0) if that step and braking
        after it keep clear of the fixed world and of every moving obstacle (one with a
        velocity) anywhere it can get to at `obstacle_speed_m_s`; else the braking set-point."""
        overrides = _overrides(params)
        raw = _with_obstacles(
            lambda boxes: self._core.shield(q0, qd0, setpoint, boxes, overrides), obstacles
        )
        action, sp, verified, bound, stop, us = raw
        return ShieldDecision(action, np.asarray(sp), verified, bound, stop, us)

    def plan_detour(
        self,
        q0: Sequence[float] | np.ndarray,
        goal: Sequence[float] | np.ndarray,
        obstacles: Iterable[Obstacle] | Scene = (),
        tool_point_m: Sequence[float] = (0.0, 0.0, 0.0),
        **params: Any,
    ) -> Detour:
        """A joint-space path from q0 to `goal` that keeps `buffer_m + detour_clearance_m` from
        the world and `buffer_m` from the arm itself (RRT-Connect, then shortcuts; a moving
        obstacle where it can be during the next control step, as a correction plans that
        step). A goal inside that margin is moved to a
        configuration near it with `tool_point_m` (in the end effector's frame) where the goal
        has it. A hint to execute through `correct`, never a certificate: `Detour.waypoints` is
        None when there is none (`why`)."""
        overrides = _overrides(params)
        tool = [float(v) for v in tool_point_m]
        raw = _with_obstacles(
            lambda boxes: self._core.plan_detour(q0, goal, tool, boxes, overrides), obstacles
        )
        flat, why, iterations, checks, moved, us = raw
        waypoints = None if flat is None else np.asarray(flat).reshape(-1, self._dof)
        return Detour(waypoints, why, iterations, checks, moved, us)

    def planned_against(
        self, obstacles: Iterable[Obstacle] | Scene = (), step: int = 0, **params: Any
    ) -> list[dict]:
        """The obstacles as a correction plans and checks its step `step` (from step·dt_s to
        (step + 1)·dt_s) against them (SAFE-14): a moving one (with a velocity) by where it
        can be during that step, a capsule with its radius grown or a box with `margin_m`
        (the box grown by that much in every direction, a rounded box); a fixed one as it is.
        One dict per obstacle, in order, with its obstacle fields."""
        if type(step) is not int or not 0 <= step < 2**32:
            raise ValueError(f"step: expected a step index of the plan, got {step!r}")
        overrides = _overrides(params)
        raw = _with_obstacles(
            lambda boxes: self._core.planned_against_json(boxes, step, overrides), obstacles
        )
        return json.loads(raw)

    def clearance(
        self, q: Sequence[float] | np.ndarray, obstacles: Iterable[Obstacle] | Scene = ()
    ) -> tuple[float, str]:
        """The exact clearance at q (m) and the pair that sets it."""
        return _with_obstacles(lambda boxes: self._core.clearance(q, boxes), obstacles)

    def fk(self, q: Sequence[float] | np.ndarray) -> dict:
        """Every link's world pose and every collision capsule at q: `ikq-corrector fk`'s
        document, its points and quaternions as arrays (`position_m` (3,), `quat_wxyz` (4,),
        a capsule's `a_m` and `b_m` (3,))."""
        doc = json.loads(self._core.fk_json(q))
        for part in doc.values():
            for item in part:
                for key in _FK_ARRAYS:
                    if key in item:
                        item[key] = np.asarray(item[key])
        return doc

    def eef_pose(self, q: Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The end-effector link's world pose at q: position (m, (3,)) and rotation (3, 3)."""
        position, rotation = self._core.eef_pose(q)
        return np.asarray(position), np.asarray(rotation)

    def controller(self, **params: Any) -> Controller:
        """The arm's joint-position controller as the corrector plans with it under these
        parameters (`tracking_model`: "pd", the controller's exact response, or "velocity",
        arriving at each set-point): `Controller.step` imagines one control step."""
        return Controller(self._core.controller(_overrides(params)))

    def params(self, **overrides) -> dict:
        """This robot's parameters: its defaults (what a request that sets nothing gets) with
        `overrides` applied, merged and validated as a request's are (a `ValueError` names the
        field)."""
        if not overrides:
            return json.loads(self._core.params_json())["defaults"]
        return json.loads(self._core.resolved_json(json.dumps(overrides)))

    def param_ranges(self) -> dict:
        """Every parameter's range and the other request limits (`ikq-corrector params`)."""
        doc = json.loads(self._core.params_json())
        return {"ranges": doc["ranges"], "also": doc["also"]}
