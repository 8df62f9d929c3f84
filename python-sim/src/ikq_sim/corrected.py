"""iKinQP-RL (the paper's Algorithm 1) on one simulator: propose, correct, execute the first n of
the m corrected points, stop early when done, when an obstacle appeared that the plan did not
know, or when the measured arm leaves the plan's tube (the corrector's own bound on what its
certificates still cover), ask again. The loop decides with
what a real robot has: the measured joint state and the corrector's replies; the simulator's
geometry only measures the outcome (`ikq_sim.episode.MeasuredEnv`).

The corrector is reached through a client with `solve(request: Request) -> Correction | None` and
`params: dict`, the fully resolved corrector parameters it sends with every request (the
robot's defaults with any overrides): the loop reads the buffer and the proposal clip from
them, so the loop and the corrector never disagree. None from `solve` means no answer in time,
and the arm then holds (braking; never an uncorrected action). This module ships the local
client (the corrector in-process, through the `ikinqp` module), which also answers the shield
mode (`shield(...)`, `ikq_sim.shielded`); the Zenoh client is `ikq_sim.remote.ZenohCorrector`
(corrections only: the service does not serve the shield).
"""

from __future__ import annotations

import functools
import json
import math
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ikq_sim import task_model
from ikq_sim.correction import Correction, Point, Request, Status

LAST_SAFE_MARGIN_M = 0.01  # q0 becomes q_last_safe when this far beyond the buffer

HOLD_BRAKE_S = 0.2  # a holding arm's set-point leads against its velocity by this much time


def brake_unit(q_hold, q_now, qd_now=None, scale_rad: float = task_model.ACTION_SCALE_RAD):
    """Hold = brake, then stay: the set-point goes back to where the hold began and, while the
    arm still moves, further against its velocity (up to the controller's per-step reach,
    `scale_rad`), so the position controller takes the momentum out instead of letting it
    carry the arm on. The arm's action in [-1, 1] (`ikq_sim.arm_io`: `command`)."""
    target = q_hold if qd_now is None else q_hold - HOLD_BRAKE_S * np.asarray(qd_now)
    return np.clip((target - q_now) / scale_rad, -1.0, 1.0)


def hold_action(q_hold: np.ndarray, q_now: np.ndarray, qd_now: np.ndarray | None = None):
    """The reach task's holding action (`brake_unit`, the gripper closed on the peg)."""
    return np.r_[brake_unit(q_hold, q_now, qd_now), 1.0]


def drift_m(reply: Correction, q_measured: np.ndarray, point: Point) -> float:
    """How far (m) any point of the corrector's collision shapes can be from where the plan put
    it, the arm being measured at `q_measured` instead of at `point` (the reply's tube,
    `drift_m_per_rad`): the point's certificate minus this is a clearance bound."""
    return float(reply.drift_m_per_rad @ np.abs(np.asarray(q_measured) - point.q_rad))


def stays_on_plan(reply: Correction, k: int, q_measured: np.ndarray, params: dict) -> bool:
    """SAFE-12: after executing points[k], go on to points[k + 1] only while the arm's drift
    from the plan leaves the next step its whole tracking margin: drift <= min(certificate of
    k, certificate of k + 1) - buffer - tracking margin. Otherwise stop and re-plan from the
    measured state (the corrector then checks it exactly)."""
    points = reply.points
    certified = min(points[k].min_distance_m, points[k + 1].min_distance_m)
    room = certified - float(params["buffer_m"]) - float(params["tracking_margin_m"])
    return drift_m(reply, q_measured, points[k]) <= room


class LaggedStep:
    """`execution = "paper-unscaled"`'s certificate of the executed motion: the arm lags its plan
    there, so the plan's tube does not describe it. Before each step, the arm's state at the end
    of it under the commanded set-point is predicted with the corrector's own controller model
    (`ikinqp.Corrector.controller`) and checked with its exact clearance against the scene the
    plan was asked with, the fixed world and the arm itself: it must keep `buffer_m +
    tracking_margin_m` (where the arm is already closer than that, get no closer) and never
    come within `buffer_m`, the rule the corrector keeps its own points to. Fixed obstacles
    only: a moving one may be elsewhere by the end of the step."""

    def __init__(self, robot: str, params: dict):
        import ikinqp

        from ikq_sim.detour import arm_controller

        self.core = ikinqp.Corrector(robot)
        self.controller = arm_controller(self.core, params)
        self.buffer_m = float(params["buffer_m"])
        self.keep_m = self.buffer_m + float(params["tracking_margin_m"])

    def keeps_clear(self, q, qd, setpoint, obstacles) -> bool:
        q_next, _ = self.controller.step(q, qd, np.asarray(setpoint) - q)
        now_m = self.core.clearance(q, obstacles)[0]
        then_m = self.core.clearance(q_next, obstacles)[0]
        return then_m >= self.buffer_m and then_m >= min(self.keep_m, now_m)


def resolved_params(overrides: dict | None = None, robot: str = task_model.DEFAULT_ARM) -> dict:
    """`robot`'s default parameters (`ikq-corrector params`) with `overrides` applied, by the
    corrector's own merge: a bad one is refused here, naming the field (`params.<name>`)."""
    import ikinqp

    return ikinqp.Corrector(robot).params(**(overrides or {}))


@functools.cache
def default_buffer_m() -> float:
    """The corrector's default `buffer_m` (m), from the one definition of its parameters (what
    the exporter keeps its poses and self pairs to)."""
    return float(resolved_params()["buffer_m"])


def start_problem(scenario, overrides: dict | None = None) -> str | None:
    """What keeps the scenario's start from being a corrected episode's first state, in the
    corrector's own model: a joint outside its range (beyond the corrector's tolerance), or a
    clearance inside the buffer from the table, the mount, the arm itself or an obstacle there
    from step 0 (where the file puts it), naming the pair and the distance. None when clear."""
    import ikinqp

    core = ikinqp.Corrector(scenario.robot)
    buffer_m = resolved_params(overrides, scenario.robot)["buffer_m"]
    q = np.asarray(scenario.initial_q_rad)
    obstacles = [o.wire(o.center_m) for o in scenario.obstacles if o.appear_at_step == 0]
    try:
        start = core.correct(q, np.zeros_like(q), q, obstacles, buffer_m=buffer_m)
    except ValueError as e:
        return f"initial.q_rad: {str(e).removeprefix('invalid ')}"
    d = float(start.point_min_distance_m[0])
    if d < buffer_m:
        _, pair = core.clearance(q, obstacles)
        state = "in collision" if d < 0 else "inside the buffer"
        return (
            f"initial.q_rad: the start is {state}: {pair} at {d:.4f} m (the buffer is {buffer_m} m)"
        )
    return None


class LocalCorrector:
    """The corrector in-process (`ikinqp.Corrector.correct_json`: exactly what `ikq-corrector
    solve` answers), with the model of the robot the request names (`"robot"`, default the
    Kinova) and that robot's defaults with `overrides`, fully resolved; `params` are those of
    `robot`. A reply that took longer than `timeout_s` counts as none, as a late one from the
    service would. `tool=False`: the arm holds no tool (`ikinqp.Corrector(..., tool=False)`)."""

    def __init__(
        self,
        timeout_s: float = 1.0,
        overrides: dict | None = None,
        robot: str = task_model.DEFAULT_ARM,
        tool: bool = True,
    ):
        self.timeout_s = timeout_s
        self.tool = tool
        self.overrides = dict(overrides or {})
        self._params = {robot: resolved_params(self.overrides, robot)}
        self.params = self._params[robot]
        self._cores: dict[str, object] = {}

    def params_for(self, robot: str) -> dict:
        if robot not in self._params:
            self._params[robot] = resolved_params(self.overrides, robot)
        return self._params[robot]

    def core(self, robot: str):
        """The in-process corrector of `robot` (loaded on first use)."""
        import ikinqp

        if robot not in self._cores:
            self._cores[robot] = ikinqp.Corrector(robot, tool=self.tool)
        return self._cores[robot]

    def solve(self, request: Request) -> Correction | None:
        robot = request.robot or task_model.DEFAULT_ARM
        core = self.core(robot)
        body = request.json(self.params_for(robot))
        t0 = time.perf_counter()
        reply = core.correct_json(body)
        if time.perf_counter() - t0 > self.timeout_s:
            return None
        return Correction.from_json(json.loads(reply))

    def shield(self, robot: str, q0, qd0, setpoint, obstacles: list[dict]):
        """The shield's decision on a set-point (`ikinqp.Corrector.shield`, docs/shield.md) with
        `robot`'s resolved parameters: run it, or brake."""
        return self.core(robot).shield(q0, qd0, setpoint, obstacles, **self.params_for(robot))

    def close(self) -> None:
        """Nothing to stop (kept so every client can be closed alike)."""


def workspace_target_dir() -> Path | None:
    """Where a development checkout builds its binaries: $CARGO_TARGET_DIR, else the `target/`
    of the nearest directory at or above the working directory that holds a `Cargo.lock`."""
    env = os.environ.get("CARGO_TARGET_DIR")
    if env:
        return Path(env)
    here = Path.cwd().resolve()
    return next((d / "target" for d in (here, *here.parents) if (d / "Cargo.lock").is_file()), None)


def find_binary(name: str, env_var: str) -> Path:
    """A workspace binary: `env_var` if set, else the release or debug build of the checkout
    the command runs in (`workspace_target_dir`), else `name` on PATH (an installed one)."""
    env = os.environ.get(env_var)
    if env:
        return Path(env)
    target = workspace_target_dir()
    for profile in ("release", "debug") if target else ():
        p = target / profile / name
        if p.is_file():
            return p
    on_path = shutil.which(name)
    if on_path:
        return Path(on_path)
    raise FileNotFoundError(f"{name} not built: run `cargo build --release` or set {env_var}")


@dataclass
class CorrectionStats:
    calls: int = 0
    latencies_ms: list[float] = field(default_factory=list)  # round trip as the worker sees it
    corrected: int = 0  # replies whose trajectory differs from plain tracking
    failsafe: int = 0
    truncated: int = 0
    held: int = 0  # no answer in time (or rejected): the arm held still
    evading: int = 0  # replies that evaded a moving obstacle (SAFE-14)
    off_plan: int = 0  # segments stopped early: the measured arm left the plan's tube
    scene_changes: int = 0  # segments stopped early: an obstacle appeared after the request
    executed_points: int = 0  # simulator steps driven by a corrected point
    wait_s: float = 0.0
    detour: object = None  # `ikq_sim.detour.DetourStats` where detours ran


def visible_obstacles(env) -> list[dict]:
    """The obstacles the robot's perception reports now: the scenario's, once they appeared,
    where this episode placed them and their paths have moved them; one on a path also with
    its velocity over the last control step and its bounds (`ReachEnv.obstacle_motion`: the
    corrector predicts it under them, SAFE-14)."""
    task = env.task
    seen = []
    for i, (o, c) in enumerate(zip(task.scenario.obstacles, task.obstacle_centers_m, strict=True)):
        if o.appear_at_step <= task.timestep:
            wire = task.obstacle_now(i).wire(c)
            seen.append({**wire, **task.obstacle_motion(i)} if o.moves else wire)
    return seen


def points_per_correction(params: dict) -> int:
    """The points a correction returns under `params`: the start and one per step (`t1_s /
    dt_s`). `n_points` counts the points executed after the start, so it is at most this; this
    many (the paper's "all") executes every point after the start. The orchestrator's
    `points_per_correction` is the same rule."""
    return round(float(params["t1_s"]) / float(params["dt_s"])) + 1


STOP_REASONS = ("done", "n_points", "scene_change", "off_plan", "held")
EXECUTIONS = ("setpoint", "paper-unscaled")  # `params.execution`


class CorrectedExecution:
    """Algorithm 1's inner step: one proposal of the policy corrected and executed. `step(action)`
    proposes q1 = q0 + clip(step), the step the action asks for (or toward a detour's next
    point) clipped per joint to ±`action_clip_rad`, asks `client` for a correction against the
    obstacles `obstacles(env)` reports (default: the scenario's visible ones) and executes its first
    `n_points` points, stopping early as the module's docstring says; with no usable answer the
    arm holds for one step. It returns what `env.step` returns for the last simulator step, the
    rewards summed, and `info["correction"]`: the reply's status, the points executed, the lowest
    certificate among them (m), the round trip (ms) and why it stopped (`STOP_REASONS`).

    `arm` reads and drives the env's arm (`ikq_sim.arm_io`; default `ReachArm(env)`: `env` is
    then a `ReachGymEnv`, or a wrapper of one). For another env `obstacles` must be given.
    `trace`, if given, is called after every simulator step (see `ikq_sim.worker.TraceSink`)."""

    def __init__(
        self, env, client, n_points: int, trace=None, obstacles=None, detours=None, arm=None
    ):
        from ikq_sim.arm_io import ReachArm

        self.arm = arm if arm is not None else ReachArm(env)
        reach = isinstance(self.arm, ReachArm)
        if not reach and obstacles is None:
            raise ValueError(
                "obstacles: required for an env other than the reach task (a callable of the "
                "env, e.g. ikq_sim.arm_io.mujoco_obstacles; [] for none beyond the model's cell)"
            )
        most = points_per_correction(client.params)
        if not 1 <= n_points <= most:
            raise ValueError(
                f"n_points must be in 1..={most} (the points of one correction: "
                f"t1_s / dt_s + 1), got {n_points}"
            )
        self.env = env
        self.sim = self.arm.task if reach else None  # the reach task's, for its scenario
        self.client = client
        self.n_points = n_points
        self.trace = trace
        if obstacles is None:
            obstacles = visible_obstacles
        self.obstacles = obstacles if callable(obstacles) else lambda env: list(obstacles)
        self.buffer_m = float(client.params["buffer_m"])
        self.clip_rad = float(client.params["action_clip_rad"])
        self.execution = client.params["execution"]
        if self.execution not in EXECUTIONS:
            raise ValueError(
                f"invalid params.execution: {self.execution!r}; valid: {', '.join(EXECUTIONS)}"
            )
        self.lagged = None  # paper-unscaled: each lagging step checked before it is commanded
        if self.execution == "paper-unscaled":
            if self.sim is None:
                raise ValueError("invalid params.execution: 'paper-unscaled' is the reach task's")
            if any(o.moves for o in self.sim.scenario.obstacles):
                raise ValueError(
                    "invalid params.execution: 'paper-unscaled' is for scenes whose obstacles "
                    f"stand still; {self.sim.scenario.name!r} has moving ones"
                )
            self.lagged = LaggedStep(self.arm.robot, client.params)
        self.stats = CorrectionStats()
        self.detours = detours  # `ikq_sim.detour.Detours`, or None (detour = "off")
        if detours is not None:
            self.stats.detour = detours.stats
        self.action = None  # the policy's last action
        self.last_reply: Correction | None = None  # the last step's usable reply, if any
        self.q_last_safe: np.ndarray | None = None
        self.q_hold: np.ndarray | None = None

    def step(self, action):
        arm = self.arm
        self.action = action  # the policy's, for what `arm.command` keeps of it (a gripper)
        q0, qd0 = arm.q(), arm.qd()
        scene = self.obstacles(self.env)
        eef_target = getattr(arm, "eef_target", None)
        if eef_target is not None:  # the policy speaks poses: the corrector solves the IK
            return self._step(q0, qd0, None, scene, eef_target(action, q0))
        target = q0 + arm.step_rad(action, q0)
        if self.detours is not None:
            target = self.detours.proposal(q0, target)
        # The proposal is formed here, and only here clipped: the corrector aims at it as given.
        q1 = q0 + np.clip(target - q0, -self.clip_rad, self.clip_rad)
        out = self._step(q0, qd0, q1, scene)
        if self.detours is not None:
            self.detours.observe(q0, q1, arm.q(), arm.qd(), self.last_reply, scene)
        return out

    def _step(self, q0, qd0, q1, scene, eef_target=None):
        """One corrected step toward the joint target q1, or (q1 None) toward `eef_target`,
        whose joint proposal is then, for the trace, where the corrector's points end."""
        arm, stats, trace = self.arm, self.stats, self.trace
        request = Request(
            q0_rad=q0,
            qd0_rad_s=qd0,
            q1_rad=q1,
            obstacles=scene,
            q_last_safe_rad=self.q_last_safe,
            robot=arm.robot,
            eef_target=eef_target,
        )
        t0 = time.perf_counter()
        reply = self.client.solve(request)
        self.last_reply = reply if reply is not None and reply.usable else None
        dt = time.perf_counter() - t0
        stats.calls += 1
        stats.wait_s += dt
        stats.latencies_ms.append(1e3 * dt)
        if q1 is None:
            q1 = reply.points[-1].q_rad if reply is not None and reply.usable else q0
        if reply is None or not reply.usable:
            stats.held += 1
            self.q_hold = q0 if self.q_hold is None else self.q_hold
            status = "timeout" if reply is None else reply.status.value
            version = 0 if reply is None else reply.scene_version
            obs, reward, terminated, truncated, info = self._hold(
                self.q_hold, q1, status, dt, version, scene
            )
            info = {**info, "correction": _info(status, 0, float("nan"), dt, "held")}
            return obs, reward, terminated, truncated, info
        self.q_hold = None
        stats.failsafe += reply.status is Status.FAILSAFE
        stats.truncated += reply.status is Status.TRUNCATED
        stats.evading += reply.status is Status.EVADING
        stats.corrected += reply.corrected_steps > 0
        points = reply.points
        if points[0].min_distance_m >= self.buffer_m + LAST_SAFE_MARGIN_M:
            self.q_last_safe = q0
        last = min(self.n_points, len(points) - 1)
        total_reward, lowest, reason, executed = 0.0, math.inf, "n_points", 0
        for k in range(1, last + 1):
            point = points[k]
            q_now, qd_now = arm.q(), arm.qd()
            unit, setpoint = self._action(point, q_now)
            if self.lagged is not None and not self.lagged.keeps_clear(
                q_now, qd_now, setpoint, scene
            ):
                stats.off_plan += 1  # the lagging arm would leave what is certified
                reason = "off_plan"
                if executed == 0:  # this step holds, and the next asks again
                    obs, reward, terminated, truncated, info = self._hold(
                        q_now, q1, reply.status.value, dt, reply.scene_version, scene
                    )
                    total_reward += reward
                break
            obs, reward, terminated, truncated, info = self.env.step(arm.command(unit, self.action))
            total_reward += reward
            lowest = min(lowest, point.min_distance_m)
            stats.executed_points += 1
            executed += 1
            if trace is not None:
                trace(
                    source="corrected",
                    proposed_q_rad=q1,
                    executed_q_rad=setpoint,
                    status=reply.status.value,
                    latency_ms=1e3 * dt,
                    certificate_m=point.min_distance_m,
                    scene_version=reply.scene_version,
                    obstacles=scene,
                    planned_step=k - 1,
                    from_detour=self.detours is not None and self.detours.steering,
                )
            if terminated or truncated:
                reason = "done"
                break
            if k == last:
                break
            if self.obstacles(self.env) != scene:  # the plan never saw what appeared
                stats.scene_changes += 1
                reason = "scene_change"
                break
            if self.lagged is None and not stays_on_plan(reply, k, arm.q(), self.client.params):
                stats.off_plan += 1
                reason = "off_plan"
                break
        info = {**info, "correction": _info(reply.status.value, executed, lowest, dt, reason)}
        return obs, total_reward, terminated, truncated, info

    def _hold(self, q_hold, q1, status: str, dt: float, scene_version: int, scene):
        """One step holding at `q_hold` (braking, `brake_unit`), traced; `env.step`'s return."""
        arm = self.arm
        unit = brake_unit(q_hold, arm.q(), arm.qd(), arm.setpoint_limit_rad)
        out = self.env.step(arm.command(unit, self.action))
        if self.trace is not None:
            self.trace(
                source="hold",
                proposed_q_rad=q1,
                executed_q_rad=q_hold,
                status=status,
                latency_ms=1e3 * dt,
                certificate_m=float("nan"),
                scene_version=scene_version,
                obstacles=scene,
            )
        return out

    def _action(self, point: Point, q_measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The arm's action for one corrected point, measured at `q_measured`, and the set-point
        it commands (`params.execution`)."""
        scale = self.arm.setpoint_limit_rad
        if self.execution == "paper-unscaled":
            # Algorithm 1, line 8, read literally: the step in radians is the action, and the
            # controller moves its set-point `scale` per unit of it: the arm lags the plan.
            arm = np.clip(point.q_rad - q_measured, -1.0, 1.0)
            return arm, q_measured + scale * arm
        # The set-point that makes the controller arrive at the point (= the point itself
        # under the corrector's velocity model).
        arm = np.clip((point.setpoint_rad - q_measured) / scale, -1.0, 1.0)
        return arm, point.setpoint_rad


def _info(status: str, executed: int, certificate_m: float, dt_s: float, reason: str) -> dict:
    return {
        "status": status,
        "executed_points": executed,
        "certificate_m": certificate_m,
        "latency_ms": 1e3 * dt_s,
        "stopped": reason,
    }


def detours_for(env, policy, params: dict):
    """The loop's detours (`ikq_sim.detour`) where `params["detour"]` asks for them, planned by
    the corrector's library in-process with the same parameters; None for "off"."""
    mode = params.get("detour", "off")
    if mode == "off":
        return None
    if mode != "imagined":
        raise ValueError(f"invalid params.detour: {mode!r}; valid: 'off', 'imagined'")
    import ikinqp

    from ikq_sim.detour import Detours, imagine

    task = env.task if hasattr(env, "task") else env.unwrapped.task
    core = ikinqp.Corrector(task.arm.name)
    goal_m = task.scenario.goal_m
    tool_m = task_model.peg_tip_local_m()

    def tool_at(q):
        position, rotation = core.eef_pose(q)
        return position + rotation @ tool_m

    return Detours(
        int(params["detour_stall_steps"]),
        imagine=lambda q, qd, obstacles: imagine(policy, core, goal_m, q, qd, params, obstacles),
        plan=lambda q, goal, obstacles: core.plan_detour(
            q, goal, obstacles, tool_point_m=tool_m, **params
        ),
        tool_at=tool_at,
        buffer_m=float(params["buffer_m"]),
        moving_m_s=float(params["yield_min_speed_m_s"]),
        wait_steps=int(params["detour_wait_steps"]),
    )


def run_corrected(env, policy, client, n_points: int, first_obs, trace=None) -> CorrectionStats:
    """Algorithm 1 until the episode ends. n_points counts the points executed after the start
    point; `points_per_correction` (the paper's "all") executes every point after the start.
    `trace`, if given, is called after every simulator step with keyword fields (see
    `ikq_sim.worker.TraceSink`)."""
    execution = CorrectedExecution(
        env, client, n_points, trace, detours=detours_for(env, policy, client.params)
    )
    obs, done = first_obs, False
    while not done:
        obs, _, terminated, truncated, _ = execution.step(policy.act(obs))
        done = terminated or truncated
    return execution.stats
