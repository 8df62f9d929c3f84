"""The shield mode (`mode = "shield"`, issue 18's comparison; the SaRA idea): every control
step the policy's own action runs unchanged unless the corrector's shield
(`ikinqp.Corrector.shield`, docs/shield.md) finds that executing it and then braking could
bring the arm within the buffer of the fixed world, of itself, or of where a moving obstacle
can be at its speed bound; then the arm brakes instead. Like the corrected mode it decides
with the measured joint state, the corrector's own model and the obstacles perception
reports (`ikq_sim.corrected.visible_obstacles`); the simulator's geometry only measures.

The shield is asked through the same kind of client as the corrected mode's
(`ikq_sim.corrected.LocalCorrector`: the Rust library in-process through the `ikinqp` module),
with its fully resolved parameters (the job's): it assumes no point of a moving obstacle moves
faster than its speed bound (its own `max_speed_m_s`, which perception reports from the
scenario, else `obstacle_speed_m_s`; the corrector uses the same bound).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ikq_sim import task_model


@dataclass
class ShieldStats:
    steps: int = 0
    brakes: int = 0  # steps the shield replaced the policy's action by braking
    unverified: int = 0  # brakes whose own plan could not be shown to keep clear
    intended: int = 0  # steps that ran the policy's action unchanged
    decision_ms: list[float] = field(default_factory=list)
    wait_s: float = 0.0


class ShieldedExecution:
    """One control step in shield mode: `step(action)` asks the shield about the policy's
    set-point q + clip(action)·scale and runs `action` unchanged or the brake (the policy's
    gripper command kept). Returns what `env.step` returns, with `info["shield"]`: the action,
    whether verified, the plan's clearance bound (m) and the decision's time (ms)."""

    def __init__(self, env, client, trace=None, obstacles=None):
        from ikq_sim.corrected import visible_obstacles

        self.env = env
        self.sim = env.task if hasattr(env, "task") else env.unwrapped.task
        self.client = client  # with `shield(robot, q0, qd0, setpoint, obstacles)`
        self.trace = trace
        self.obstacles = obstacles or visible_obstacles
        self.stats = ShieldStats()

    def step(self, action):
        sim, stats = self.sim, self.stats
        action = np.asarray(action, dtype=float)
        q0, qd0 = sim.arm_q(), sim.arm_qd()
        dof = len(q0)
        setpoint = q0 + np.clip(action[:dof], -1.0, 1.0) * task_model.ACTION_SCALE_RAD
        scene = self.obstacles(self.env)
        t0 = time.perf_counter()
        d = self.client.shield(sim.arm.name, q0, qd0, setpoint, scene)
        dt = time.perf_counter() - t0
        stats.steps += 1
        stats.wait_s += dt
        stats.decision_ms.append(1e3 * dt)
        if d.action == "intended":
            stats.intended += 1
            executed = action
        else:
            stats.brakes += 1
            stats.unverified += not d.verified
            arm = np.clip((d.setpoint_rad - q0) / task_model.ACTION_SCALE_RAD, -1.0, 1.0)
            executed = np.r_[arm, action[dof:]]
        obs, reward, terminated, truncated, info = self.env.step(executed)
        if self.trace is not None:
            self.trace(
                source="policy" if d.action == "intended" else "shield",
                proposed_q_rad=setpoint,
                executed_q_rad=d.setpoint_rad,
                status=d.action if d.verified else f"{d.action} (unverified)",
                latency_ms=1e3 * dt,
                certificate_m=d.clearance_bound_m,
                scene_version=0,
                obstacles=scene,
            )
        info = {
            **info,
            "shield": {
                "action": d.action,
                "verified": d.verified,
                "clearance_bound_m": d.clearance_bound_m,
                "decision_ms": 1e3 * dt,
            },
        }
        return obs, reward, terminated, truncated, info


def run_shielded(env, policy, client, first_obs, trace=None) -> ShieldStats:
    """The shield mode until the episode ends, asking `client` (`ShieldedExecution`)."""
    execution = ShieldedExecution(env, client, trace)
    obs, done = first_obs, False
    while not done:
        obs, _, terminated, truncated, _ = execution.step(policy.act(obs))
        done = terminated or truncated
    return execution.stats
