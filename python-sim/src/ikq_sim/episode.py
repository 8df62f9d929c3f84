"""One episode, the same for `ikq-rollout` and `ikq-worker`: the env measured with MuJoCo's own
geometry after every reset and step (`MeasuredEnv`), the episode loop in `baseline`,
`ikinqp-rl` or `shield` mode (`run_episode`), and what it measures (`EpisodeResult`)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ikq_sim import task_model
from ikq_sim.modes import Mode
from ikq_sim.stats import percentile


@dataclass
class EpisodeResult:
    episode: int
    seed: int
    collided: bool
    first_contact: str
    first_contact_kind: str
    first_contact_time_s: float
    success: bool
    min_distance_m: float
    min_distance_pair: str
    steps: int
    sim_s: float
    wall_s: float
    corrector_calls: int = 0
    corrector_p50_ms: float = math.nan
    corrector_p99_ms: float = math.nan
    corrector_wait_s: float = 0.0
    interventions: int = 0
    failsafe: int = 0
    truncated: int = 0
    held: int = 0
    evading: int = 0  # replies that evaded a moving obstacle (SAFE-14)
    stalled_steps: int = 0  # detours on: steps the arm was stuck behind a limit (issue 33)
    detours_started: int = 0  # ... detours planned and followed
    detours_completed: int = 0  # ... followed to their end
    detour_steps: int = 0  # ... proposals that came from a detour instead of the policy
    off_plan_stops: int = 0  # segments stopped because the measured arm left the plan's tube
    scene_change_stops: int = 0  # segments stopped because an obstacle appeared
    uncorrected_steps: int = 0  # simulator steps driven by the policy's own action
    success_any_step: bool = False  # the peg in the success window at some step
    goal_terminated: bool = False  # ended at the reward termination, not at the horizon
    unverified: int = 0  # shield: brakes whose own plan could not be shown to keep clear
    time_to_goal_s: float = math.nan  # when the peg was first in the success window
    # the arm's fastest joint at the first contact (rad/s): below ARM_AT_REST_RAD_S it was at rest
    first_contact_arm_speed_rad_s: float = math.nan
    latencies_ms: list = field(default_factory=list, repr=False)  # every correction round trip
    detour_decision_ms: list = field(default_factory=list, repr=False)  # imagine (+ plan) times


class MeasuredEnv:
    """The gym env plus MuJoCo's clearance after every reset and step (the honest measure), and
    whether the peg was in the success window at some step and the episode ended at the goal."""

    def __init__(self, env):
        self.env = env
        self.task = env.task
        self.min_distance_m = math.inf
        self.min_pair = ""
        self.last_distance_m = math.inf
        self.last_pair = ""
        self.steps = 0
        self.success_any_step = False
        self.goal_terminated = False
        self.time_to_goal_s = math.nan

    def _measure(self):
        self.last_distance_m, pair = self.task.min_distance_m()
        self.last_pair = pair
        if self.last_distance_m < self.min_distance_m:
            self.min_distance_m, self.min_pair = self.last_distance_m, pair

    def reset(self, seed):
        self.min_distance_m, self.min_pair, self.steps = math.inf, "", 0
        self.success_any_step = self.goal_terminated = False
        self.time_to_goal_s = math.nan
        obs, info = self.env.reset(seed=seed)
        self._measure()
        return obs, info

    def step(self, action):
        out = self.env.step(action)
        self.steps += 1
        self._measure()
        if out[4]["is_success"] and not self.success_any_step:
            self.success_any_step = True
            self.time_to_goal_s = self.steps * self.task.control_timestep
        self.goal_terminated = bool(out[2])
        return out


def run_episode(
    env: MeasuredEnv,
    policy,
    episode: int,
    seed: int,
    mode: Mode | str = Mode.BASELINE,
    client=None,
    n_points: int = 7,
    trace=None,
    on_reset=None,
) -> EpisodeResult:
    """One episode: `baseline` sends the policy's action straight to the simulator;
    `ikinqp-rl` corrects every proposal first (Algorithm 1, see `ikq_sim.corrected`) with
    `client`; `shield` runs the policy's action unless `client`'s shield brakes
    (`ikq_sim.shielded`; a client with `shield`, `ikq_sim.corrected.LocalCorrector`).
    `on_reset(env)`, if given, is called once the episode is reset, before its first step;
    `trace(**fields)`, if given, after every simulator step."""
    from ikq_sim.corrected import CorrectionStats, run_corrected

    if mode not in set(Mode):
        raise ValueError(f"mode: expected one of {', '.join(Mode)}, got {mode!r}")
    t0 = time.perf_counter()
    obs, _ = env.reset(seed)
    reset = getattr(policy, "reset", None)
    if callable(reset):  # a stochastic policy: its draws follow the episode's seed
        reset(seed)
    if on_reset is not None:
        on_reset(env)
    stats = CorrectionStats()
    uncorrected = unverified = 0
    if mode == Mode.SHIELD:
        from ikq_sim.shielded import run_shielded

        shield = run_shielded(env, policy, client, obs, trace)
        uncorrected, unverified = shield.intended, shield.unverified
        stats = CorrectionStats(
            calls=shield.steps,
            latencies_ms=shield.decision_ms,
            corrected=shield.brakes,
            wait_s=shield.wait_s,
        )
    elif mode == Mode.BASELINE:
        uncorrected = run_baseline(env, policy, obs, trace)
    else:
        stats = run_corrected(env, policy, client, n_points, obs, trace)
    return episode_result(
        env, episode, seed, stats, time.perf_counter() - t0, uncorrected, unverified
    )


class LocalEpisodes:
    """Episodes of one scenario in this process, as a worker runs them: `env` (the simulator,
    measured), `policy` (default: the shipped one of the scenario's robot) and `client`
    (`ikq_sim.corrected.LocalCorrector`: the corrector's library with `overrides` over that
    robot's defaults, for the corrected and shield modes). `env_options` go to `ReachGymEnv`.
    The one way scripts assemble a local episode (bench_episode, causes, goal_trace,
    scene_sweep)."""

    def __init__(self, scenario, overrides=None, policy=None, timeout_s=1.0, **env_options):
        from ikq_sim.corrected import LocalCorrector
        from ikq_sim.env.gym_env import ReachGymEnv
        from ikq_sim.policy.numpy_policy import NumpyPolicy

        self.env = MeasuredEnv(ReachGymEnv(scenario, **env_options))
        robot = self.env.task.arm.name
        self.policy = NumpyPolicy.load(robot=robot) if policy is None else policy
        self.client = LocalCorrector(timeout_s=timeout_s, overrides=overrides, robot=robot)

    def run(
        self,
        seed: int,
        mode: Mode | str = Mode.CORRECTED,
        n_points: int = 2,
        episode: int = 0,
        trace=None,
    ) -> EpisodeResult:
        """One episode from `seed` (`run_episode`; the baseline asks no corrector)."""
        client = None if mode == Mode.BASELINE else self.client
        return run_episode(self.env, self.policy, episode, seed, mode, client, n_points, trace)


def run_baseline(env: MeasuredEnv, policy, obs, trace=None) -> int:
    """The policy's actions straight to the simulator until the episode ends; the steps run
    (every one uncorrected). `trace(**fields)`, if given, after every step."""
    from ikq_sim.corrected import visible_obstacles

    done, steps = False, 0
    while not done:
        action = policy.act(obs)
        q0 = env.task.arm_q()
        scene = visible_obstacles(env) if trace is not None else ()
        obs, _, terminated, truncated, _ = env.step(action)
        steps += 1
        done = terminated or truncated
        if trace is not None:
            target = q0 + np.clip(action[: len(q0)], -1.0, 1.0) * task_model.ACTION_SCALE_RAD
            trace(
                source="policy",
                proposed_q_rad=target,
                executed_q_rad=target,
                status="",
                latency_ms=0.0,
                certificate_m=float("nan"),
                scene_version=0,
                obstacles=scene,
            )
    return steps


def episode_result(
    env: MeasuredEnv,
    episode: int,
    seed: int,
    stats,
    wall_s: float,
    uncorrected: int,
    unverified: int,
) -> EpisodeResult:
    """The finished episode's result: its outcome as the simulator measured it, and the
    corrector's counts (`ikq_sim.corrected.CorrectionStats`)."""
    from ikq_sim.detour import DetourStats

    sim = env.task
    mon = sim.monitor
    lat = np.asarray(stats.latencies_ms)
    detour = DetourStats() if stats.detour is None else stats.detour
    return EpisodeResult(
        episode=episode,
        seed=seed,
        collided=mon.collided,
        first_contact=mon.first_pair,
        first_contact_kind=mon.first_kind,
        first_contact_time_s=mon.first_time_s,
        first_contact_arm_speed_rad_s=mon.first_arm_speed_rad_s,
        success=bool(sim._check_success()),
        min_distance_m=env.min_distance_m,
        min_distance_pair=env.min_pair,
        steps=env.steps,
        sim_s=env.steps * sim.control_timestep,
        wall_s=wall_s,
        corrector_calls=stats.calls,
        corrector_p50_ms=percentile(lat, 50),
        corrector_p99_ms=percentile(lat, 99),
        corrector_wait_s=stats.wait_s,
        interventions=stats.corrected,
        failsafe=stats.failsafe,
        truncated=stats.truncated,
        held=stats.held,
        evading=stats.evading,
        stalled_steps=detour.stalled_steps,
        detours_started=detour.started,
        detours_completed=detour.completed,
        detour_steps=detour.detour_steps,
        detour_decision_ms=list(detour.decision_ms),
        off_plan_stops=stats.off_plan,
        scene_change_stops=stats.scene_changes,
        success_any_step=env.success_any_step,
        goal_terminated=env.goal_terminated,
        uncorrected_steps=uncorrected,
        unverified=unverified,
        time_to_goal_s=env.time_to_goal_s,
        latencies_ms=list(stats.latencies_ms),
    )
