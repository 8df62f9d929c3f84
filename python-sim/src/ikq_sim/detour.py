"""Getting over or around what blocks the arm (issue 33; `detour = "imagined"`).

The corrector projects each proposal onto the safe set; in front of a block the policy keeps
proposing the straight way and the projection stops the arm there. The loop notices it from
what a real robot has, and aims the corrector elsewhere for a while:

1. **Stalled**: a step presses when its reply was shaped by a limit (`corrected_steps` > 0:
   a collision row, a joint limit or a shrink changed the plan) and the policy's proposal asked
   the tool point to move at least `ASK_MIN_M`. `detour_stall_steps` pressing steps in a row
   over which the measured tool point covered less than `PROGRESS_MIN` of what the proposals
   asked, along what they asked (sliding along a face is no progress), are a deadlock.
2. **Where the policy wants to go** (`imagine`): the policy imagined in the corrector's own
   model without the obstacles: its observation built by forward kinematics, its actions
   applied as the joint-position controller's set-point steps and the arm moving as the
   corrector models the controller (`Corrector.controller`), until its peg settles (within
   `SETTLED_M` of the goal, or no nearer by `SETTLE_GAIN_M` over `SETTLE_STEPS`) or
   `IMAGINED_STEPS` pass; the configuration where the imagined peg
   came nearest the goal, and the least exact clearance on the way there. Where that
   configuration is within `MIN_DETOUR_M` (tool point) of the arm it is "near" (no detour);
   where the imagined way keeps the buffer from everything perceived it is "free" (nothing to
   get around; the policy goes on).
3. **A way there**: `ikinqp.Corrector.plan_detour` (RRT-Connect in joint space, every vertex
   `detour_clearance_m` beyond the buffer from the world), from the measured start.
4. **Following it**: while a detour is active each proposal is the point of the path
   `LOOKAHEAD_RAD` ahead of the measured arm (pure pursuit), corrected and certified by the
   corrector exactly as the policy's would be (SAFE-1: the detour only changes what the
   corrector aims for). It ends when the arm is within `ARRIVED_RAD` of the path's end
   (completed), or stalls again: completed where the tool point stalls within `MIN_DETOUR_M` of
   where the path ends (what is left is no detour: the Panda's own wrist rows keep its last
   joints a few hundredths of a radian short, with the peg in the goal's window), abandoned
   elsewhere (the policy proposes again, and no detour is planned for `COOLDOWN_STEPS`).
5. **Staying**: the path's end is where the policy itself would settle; the policy, back in
   charge, would turn the arm back into the block on its straight way. So a completed detour
   parks the arm at its end (proposing it) for as long as the policy, imagined again every
   `COOLDOWN_STEPS`, still settles there (tool point within `MIN_DETOUR_M`); where it wants to
   go elsewhere (the goal moved), it proposes again.
6. **Only around what stands still**: while an obstacle is measured moving at least
   `yield_min_speed_m_s` (the speed the corrector yields to: one that moves will pass), no
   detour is planned, and one being followed or parked at ends (`yielded`); nor until every
   obstacle has stood still for `detour_wait_steps` (one that has just stopped may go on: a
   person's arm that pauses). A path planned around where a person's arm was is stale a
   fraction of a second later, and following it took the arm far from the goal, where the
   policy did not find its way back (reach-across, tuning seeds 10000-10009: 6 of 10 reached
   the goal planning around moving obstacles, 4 of 10 yielding to them but not waiting, 10 of
   10 waiting 10, 20 or 40 steps). What was never seen moving is gone around at once; a
   pushed box that comes to rest, once it has stood still.

Nothing here reads the simulator's geometry: the measured joints, the replies, the
corrector's model and the obstacles perception reports.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ikq_sim import task_model

ASK_MIN_M = 0.005  # a proposal moving the tool point this far asks the arm to move
PROGRESS_MIN = 0.05  # share of what the proposals asked the executed steps must cover
IMAGINED_STEPS = 300  # the imagined policy's horizon (15 s at 20 Hz)
SETTLED_M = 0.005  # the imagined peg closer than this to the goal: settled
SETTLE_STEPS = 30  # ... or no nearer by SETTLE_GAIN_M over this many imagined steps: settled
SETTLE_GAIN_M = 0.001
MIN_DETOUR_M = 0.02  # an imagined goal with the tool point nearer than this is no detour
LOOKAHEAD_RAD = 0.2  # how far along the path each detour proposal aims (largest joint)
ARRIVED_RAD = 0.05  # within this of the path's end (largest joint): the detour is done
COOLDOWN_STEPS = 20  # after a detour ends, the policy's own steps before another
# What the imagined arm's motion depends on (`Corrector.controller`).
CONTROLLER_PARAMS = (
    "tracking_model",
    "controller_kp",
    "controller_damping_ratio",
    "setpoint_limit_rad",
    "dt_s",
)


def arm_controller(core, params: dict):
    """The arm's controller as the corrector `core` models it under `params`
    (`ikinqp.Corrector.controller`, parsed once)."""
    return core.controller(**{k: params[k] for k in CONTROLLER_PARAMS})


@dataclass
class DetourStats:
    stalled_steps: int = 0  # steps counted stalled (while the policy proposed)
    planned: int = 0  # deadlocks that asked for a detour
    started: int = 0  # detours found and followed
    completed: int = 0  # followed to the path's end
    abandoned: int = 0  # stalled again on the way
    handed_back: int = 0  # parked, the policy imagined wanting to go elsewhere: it proposes
    yielded: int = 0  # followed or parked when an obstacle moved: the policy proposes again
    not_found: int = 0  # no goal or no path (why in `reasons`)
    detour_steps: int = 0  # steps whose proposal came from a detour
    decision_ms: list[float] | None = None  # each decision's time: a deadlock's, a parked check's
    reasons: dict | None = None

    def __post_init__(self):
        self.decision_ms = [] if self.decision_ms is None else self.decision_ms
        self.reasons = {} if self.reasons is None else self.reasons


@dataclass(frozen=True)
class Imagined:
    """Where the policy would take the arm with nothing in the way (`imagine`)."""

    q_rad: np.ndarray  # the configuration where the imagined peg came nearest the goal
    clearance_m: float  # the least exact clearance on the way there, in the world as perceived


def imagine(policy, core, goal_m, q0, qd0, params: dict, obstacles=()) -> Imagined:
    """Where `policy` would take the arm from (q0, qd0) with nothing in the way, imagined in
    the corrector's model `core` (no simulator): the reach task's observation from forward
    kinematics (the eef link and the peg tip, `task_model.peg_tip_local_m`), each action
    applied as the joint-position controller's set-point step (±`setpoint_limit_rad`) and the
    arm's motion under it as the corrector models it (`Corrector.controller` with
    `params`: the controller's own response for `tracking_model = "pd"`), until the peg
    settles (module docs). The configuration where the peg came nearest `goal_m`, and how
    close that way comes to `obstacles`, the fixed world and the arm itself (exact clearance
    at every imagined step)."""
    import ikinqp

    from ikq_sim.env.gym_env import observation_of

    goal = np.asarray(goal_m, dtype=float)
    tip_local = task_model.peg_tip_local_m()
    limit = float(params["setpoint_limit_rad"])
    controller = arm_controller(core, params)
    scene = ikinqp.Scene(obstacles)
    q, qd = np.asarray(q0, dtype=float).copy(), np.asarray(qd0, dtype=float).copy()
    best_q, best_d, lowest, lowest_to_best = q.copy(), np.inf, np.inf, np.inf
    gained_at, gained_d = 0, np.inf  # the last step that came SETTLE_GAIN_M nearer
    for step in range(IMAGINED_STEPS):
        eef_m, rotation = core.eef_pose(q)
        tip = eef_m + rotation @ tip_local
        d = float(np.linalg.norm(goal - tip))
        lowest = min(lowest, core.clearance(q, scene)[0])
        if d < best_d:
            best_q, best_d, lowest_to_best = q.copy(), d, lowest
        if d < gained_d - SETTLE_GAIN_M:
            gained_at, gained_d = step, d
        if d < SETTLED_M or step - gained_at >= SETTLE_STEPS:
            break
        action = np.asarray(policy.act(observation_of(q, qd, eef_m, tip, goal, True)))
        offset = limit * np.clip(action[: len(q)], -1.0, 1.0)
        q, qd = controller.step(q, qd, offset)
    return Imagined(best_q, lowest_to_best)


def speed_m_s(obstacle: dict) -> float | None:
    """How fast perception measured `obstacle` moving (m/s; a capsule's faster end); None for
    one reported without a velocity (fixed)."""
    keys = [k for k in ("velocity_m_s", "a_velocity_m_s", "b_velocity_m_s") if k in obstacle]
    return max(float(np.linalg.norm(obstacle[k])) for k in keys) if keys else None


def moving(obstacle: dict, min_speed_m_s: float) -> bool:
    """Whether `obstacle` counts as moving: reported with a velocity at least `min_speed_m_s`
    (with 0, any obstacle reported with a velocity, standing or not, as the corrector's
    `yield_min_speed_m_s` reads it)."""
    speed = speed_m_s(obstacle)
    return speed is not None and speed >= min_speed_m_s


class Path:
    """A detour's waypoints (k, dof) and pure pursuit along them."""

    def __init__(self, waypoints: np.ndarray):
        self.waypoints = np.asarray(waypoints, dtype=float)

    def _nearest(self, q: np.ndarray) -> tuple[int, float]:
        """The segment nearest q and the fraction along it."""
        best = (0, 0.0, np.inf)
        for i, (a, b) in enumerate(zip(self.waypoints[:-1], self.waypoints[1:], strict=True)):
            d = b - a
            t = float(np.clip(np.dot(q - a, d) / max(np.dot(d, d), 1e-12), 0.0, 1.0))
            dist = float(np.linalg.norm(q - (a + t * d)))
            if dist < best[2]:
                best = (i, t, dist)
        return best[0], best[1]

    def target(self, q: np.ndarray, lookahead_rad: float | None = None) -> np.ndarray:
        """The point of the path `lookahead_rad` (largest joint) beyond the one nearest q."""
        i, t = self._nearest(q)
        w = self.waypoints
        left = LOOKAHEAD_RAD if lookahead_rad is None else lookahead_rad
        point = w[i] + t * (w[i + 1] - w[i])
        while i < len(w) - 1:
            seg = w[i + 1] - point
            length = float(np.abs(seg).max())
            if length >= left:
                return point + seg * (left / length)
            left -= length
            point, i = w[i + 1], i + 1
        return w[-1].copy()

    @property
    def end(self) -> np.ndarray:
        return self.waypoints[-1]

    def arrived(self, q: np.ndarray) -> bool:
        return float(np.abs(self.end - q).max()) <= ARRIVED_RAD


class Detours:
    """The loop's detours for one episode (module docs): `proposal` gives what to propose,
    `observe` reads what the executed step did. `imagine(q, qd, obstacles) -> Imagined` says
    where the policy wants to go and how close its own way there comes to what is around;
    `plan(q0, goal, obstacles) -> ikinqp.Detour` plans the way; `tool_at(q)` is the tool
    point's position (m) in the corrector's model; `buffer_m` the corrector's buffer;
    `moving_m_s` the speed from which an obstacle counts as moving (`yield_min_speed_m_s`)."""

    def __init__(
        self,
        stall_steps: int,
        imagine: Callable[..., Imagined],
        plan: Callable,
        tool_at: Callable[[np.ndarray], np.ndarray],
        buffer_m: float,
        moving_m_s: float,
        wait_steps: int,
    ):
        self.stall_steps = int(stall_steps)
        self.imagine = imagine
        self.plan = plan
        self.tool_at = tool_at
        self.buffer_m = float(buffer_m)
        self.moving_m_s = float(moving_m_s)
        self.wait_steps = int(wait_steps)
        self.still_steps = self.wait_steps  # steps since an obstacle last moved (none has yet)
        self.path: Path | None = None
        self.parked: np.ndarray | None = None  # a completed detour's end, held
        self.pressed: deque = deque(maxlen=self.stall_steps)  # (progress, asked) (m) per step
        self.cooldown = 0
        self.stats = DetourStats()

    @property
    def active(self) -> bool:
        return self.path is not None

    @property
    def steering(self) -> bool:
        """Whether the proposals come from a detour (followed, or parked at its end)."""
        return self.path is not None or self.parked is not None

    def proposal(self, q0: np.ndarray, q1_policy: np.ndarray) -> np.ndarray:
        if self.parked is not None:
            self.stats.detour_steps += 1
            return self.parked
        if self.path is None:
            return q1_policy
        self.stats.detour_steps += 1
        return self.path.target(q0)

    def stalled(self, q0, q1, q_after, reply) -> bool:
        """Whether the arm is stalled after this step: the last `stall_steps` steps each
        pressed (a limit shaped the reply, and the proposal asked the tool point to move at
        least `ASK_MIN_M`), and over them the tool point covered less than `PROGRESS_MIN` of
        what the proposals asked, along what they asked (sliding along a face is no progress)."""
        tool0 = self.tool_at(np.asarray(q0))
        want = self.tool_at(np.asarray(q1)) - tool0
        asked = float(np.linalg.norm(want))
        if reply is None or reply.corrected_steps == 0 or asked < ASK_MIN_M:
            self.pressed.clear()
            return False
        got = self.tool_at(np.asarray(q_after)) - tool0
        self.pressed.append((float(np.dot(got, want)) / asked, asked))
        if len(self.pressed) < self.pressed.maxlen:
            return False
        return sum(p for p, _ in self.pressed) < PROGRESS_MIN * sum(a for _, a in self.pressed)

    def observe(self, q0, q1, q_after, qd_after, reply, obstacles) -> None:
        """After a step from q0 that proposed q1 and ended at (q_after, qd_after) (measured)
        with `reply` (None: held): count a stall, end a detour, or start one."""
        stalled = self.stalled(q0, q1, q_after, reply)
        q, qd = np.asarray(q_after), np.asarray(qd_after)
        if any(moving(o, self.moving_m_s) for o in obstacles):
            self.still_steps = 0
            if self.steering:  # it will pass: the policy proposes, the corrector yields
                self.stats.yielded += 1
                self.parked = None
                self._end()
            self.stats.stalled_steps += stalled
            return
        self.still_steps += 1
        if self.still_steps < self.wait_steps:  # it has just stopped and may go on: wait
            self.stats.stalled_steps += stalled
            return
        if self.parked is not None:
            self.cooldown -= 1
            if self.cooldown <= 0:
                self.cooldown = COOLDOWN_STEPS
                t0 = time.perf_counter()
                wants = self.imagine(q, qd, obstacles)
                self.stats.decision_ms.append(1e3 * (time.perf_counter() - t0))
                if self._apart_m(wants.q_rad, self.parked) >= MIN_DETOUR_M:
                    self.stats.handed_back += 1  # it wants to go elsewhere: it proposes again
                    self.parked = None
            return
        if self.path is not None:
            if self.path.arrived(q) or (stalled and self._apart_m(q, self.path.end) < MIN_DETOUR_M):
                self.stats.completed += 1
                self.parked = self.path.end
                self._end()
            elif stalled:
                self.stats.abandoned += 1
                self._end()
            return
        self.stats.stalled_steps += stalled
        if self.cooldown > 0:
            self.cooldown -= 1
            return
        if stalled:
            self._start(q, qd, obstacles)

    def _apart_m(self, a: np.ndarray, b: np.ndarray) -> float:
        """How far apart configurations a and b put the tool point (m)."""
        return float(np.linalg.norm(self.tool_at(a) - self.tool_at(b)))

    def _end(self) -> None:
        self.path, self.cooldown = None, COOLDOWN_STEPS
        self.pressed.clear()

    def _start(self, q: np.ndarray, qd: np.ndarray, obstacles) -> None:
        self.pressed.clear()
        self.stats.planned += 1
        t0 = time.perf_counter()
        wants = self.imagine(q, qd, obstacles)
        if self._apart_m(wants.q_rad, q) < MIN_DETOUR_M:
            why = "near"  # it is where it wants to be
        elif wants.clearance_m >= self.buffer_m:
            why = "free"  # its own way there is clear: nothing to get around
        else:
            detour = self.plan(q, wants.q_rad, obstacles)
            why = detour.why
        self.stats.decision_ms.append(1e3 * (time.perf_counter() - t0))
        if why:
            self.stats.not_found += 1
            self.stats.reasons[why] = self.stats.reasons.get(why, 0) + 1
            self.cooldown = COOLDOWN_STEPS
            return
        self.stats.started += 1
        self.path = Path(detour.waypoints)
