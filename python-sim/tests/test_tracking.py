"""SAFE-9: under `tracking_model = "pd"` the corrector's points are where MuJoCo's arm actually
goes when the worker commands their set-points (the certificate covers the executed motion);
under the first-order `velocity` model the arm lags and overshoots its points."""

from __future__ import annotations

import numpy as np
import pytest

from ikq_sim import task_model
from ikq_sim.corrected import LocalCorrector, hold_action, resolved_params
from ikq_sim.correction import Correction, Point, Request, Status
from ikq_sim.env.gym_env import ReachGymEnv
from ikq_sim.env.scenario import load


def tracking_errors(model: str) -> np.ndarray:
    env = ReachGymEnv(load("train"))
    env.reset(seed=3)
    sim = env.task
    q_hold = sim.arm_q()
    for _ in range(5):  # let the reset transient settle
        env.step(hold_action(q_hold, sim.arm_q()))
    rng = np.random.default_rng(0)
    client = LocalCorrector(timeout_s=10.0, overrides={"tracking_model": model})
    errors = []
    try:
        for _ in range(6):
            q0, qd0 = sim.arm_q(), sim.arm_qd()
            reply = client.solve(Request(q0, qd0, q0 + rng.uniform(-0.2, 0.2, 7)))
            assert reply is not None and reply.usable, reply
            for point in reply.points[1:8]:
                delta = point.setpoint_rad - sim.arm_q()
                arm = np.clip(delta / task_model.ACTION_SCALE_RAD, -1.0, 1.0)
                env.step(np.r_[arm, 1.0])
                errors.append(np.abs(sim.arm_q() - point.q_rad).max())
    finally:
        client.close()
    return np.asarray(errors)


@pytest.fixture(scope="module")
def errors():
    return {m: tracking_errors(m) for m in ("pd", "velocity")}


def test_pd_points_are_where_mujoco_takes_the_arm(errors):
    pd = errors["pd"]
    assert len(pd) == 42
    # Open loop over 7 steps (the set-points were planned from predicted states): errors grow a
    # little; measured median 1.8e-3, max 5.0e-3 rad, against 0.052 and 0.15 rad for `velocity`.
    assert np.median(pd) < 3e-3 and pd.max() < 1e-2, (np.median(pd), pd.max())


def test_the_velocity_model_does_not_describe_the_arm(errors):
    assert np.median(errors["velocity"]) > 10 * np.median(errors["pd"]), errors


def test_the_first_step_after_a_reset_starts_from_the_measured_state():
    """SAFE-9 at t = 0: the reset moves the arm to the scenario's start, and the position
    controller's first set-point is taken from there, not from a cached earlier pose (which made
    the first step of every episode lurch 2 cm off its plan against the motors' torque limits)."""
    env = ReachGymEnv(load("middle"))
    for seed in (3, 4):
        env.reset(seed=seed)
        arm = env.task.robots[0]  # the reset may rebuild the robot and its controller
        controller = arm.part_controllers["right"]
        limits = env.task.mj_model.actuator_ctrlrange[arm._ref_arm_joint_actuator_indexes, 1]
        q0 = env.task.arm_q()
        env.step(np.r_[np.zeros(7), 1.0])  # hold where the arm is
        assert np.abs(env.task.arm_q() - q0).max() < 1e-3, env.task.arm_q() - q0
        assert np.all(np.abs(controller.torques) <= limits), controller.torques / limits


def overshoot_after_hold(brake: bool) -> float:
    """Drive joints 1, 2 and 4 hard for 6 steps, then hold for 12: how far (rad, max over
    joints) the arm travels past where the hold began."""
    env = ReachGymEnv(load("train"))
    env.reset(seed=3)
    sim = env.task
    push = np.zeros(8)
    push[[0, 1, 3]] = 1.0
    push[7] = 1.0
    for _ in range(6):
        env.step(push)
    q_hold = sim.arm_q()
    worst = 0.0
    for _ in range(12):
        env.step(hold_action(q_hold, sim.arm_q(), sim.arm_qd() if brake else None))
        worst = max(worst, float(np.abs(sim.arm_q() - q_hold).max()))
    return worst


def test_the_hold_brakes_the_arm_harder_than_a_fixed_setpoint():
    """SAFE-11: a hold takes the momentum out (the set-point leads against the velocity), so the
    arm stops closer to where the hold began than with a set-point fixed there."""
    braked, fixed = overshoot_after_hold(True), overshoot_after_hold(False)
    assert braked < 0.8 * fixed, (braked, fixed)  # measured 0.035 against 0.054 rad


class CertifyingClient:
    """A corrector stand-in: every point stays where the arm is, with a fixed certificate and
    the shipped model's tube."""

    def __init__(self, certificate_m: float, drift_m_per_rad):
        self.certificate_m, self.drift, self.calls = certificate_m, drift_m_per_rad, 0
        self.env = None  # set it to record the step each request is made at
        self.scenes: list[tuple] = []  # (step, the obstacle ids the request carried)
        self.params = {  # fully resolved, as every client's are
            **resolved_params(),
            "buffer_m": 0.015,
            "action_clip_rad": 0.2,
            "tracking_margin_m": 0.003,
            "execution": "setpoint",
        }

    def solve(self, request: Request) -> Correction:
        self.calls += 1
        ids = {o["id"] for o in request.obstacles}
        self.scenes.append((None if self.env is None else self.env.task.timestep, ids))
        q = np.asarray(request.q0_rad)
        point = Point(0.0, q, np.zeros(7), q, self.certificate_m)
        return Correction(Status.OK, (point,) * 11, self.drift)


def shipped_drift() -> np.ndarray:
    client = LocalCorrector()
    try:
        q = list(task_model.KINOVA3.initial_q_rad)
        return client.solve(Request(q, [0.0] * 7, q)).drift_m_per_rad
    finally:
        client.close()


@pytest.mark.parametrize("certificate_m, steps_per_call", [(0.0, 1), (10.0, 7)])
def test_a_segment_stops_when_the_arm_leaves_the_plans_tube(certificate_m, steps_per_call):
    """SAFE-12: the loop goes on to a segment's next point only while the measured arm's drift
    from the plan, bounded with the corrector's own model (`drift_m_per_rad`), leaves that point
    its tracking margin; no simulator geometry. A plan certified at 0 m (no room) stops after
    every point; one certified at 10 m runs its n points."""
    from ikq_sim.corrected import run_corrected
    from ikq_sim.episode import MeasuredEnv
    from ikq_sim.policy.numpy_policy import NumpyPolicy

    env = MeasuredEnv(ReachGymEnv(load("train")))
    obs, _ = env.reset(3)
    client = CertifyingClient(certificate_m, shipped_drift())
    stats = run_corrected(env, NumpyPolicy.load(None), client, 7, obs)
    assert env.steps == 200
    assert stats.executed_points == env.steps
    assert client.calls == -(-env.steps // steps_per_call)
    assert stats.off_plan == (env.steps - 1 if steps_per_call == 1 else 0)  # the last: done


def test_a_segment_stops_when_an_obstacle_appears_that_the_plan_did_not_know():
    """SAFE-12: a plan is certified only for the scene it was asked with. When perception
    reports a new obstacle mid-segment, the loop stops and asks again with it, even though the
    plan's own tube still has room (here a stand-in certifying 10 m: segments of 7 points)."""
    from ikq_sim.corrected import run_corrected
    from ikq_sim.env.scene_gen import generate
    from ikq_sim.episode import MeasuredEnv
    from ikq_sim.policy.numpy_policy import NumpyPolicy

    scenario = generate("late", 3)
    appear = sorted({o.appear_at_step for o in scenario.obstacles})
    assert all(s % 7 for s in appear), appear  # each appears inside a 7-point segment
    env = MeasuredEnv(ReachGymEnv(scenario))
    obs, _ = env.reset(3)
    client = CertifyingClient(10.0, shipped_drift())
    client.env = env
    stats = run_corrected(env, NumpyPolicy.load(None), client, 7, obs)
    assert stats.scene_changes == len(appear)
    for step in appear:  # a request is made at the very step each obstacle appears, with it
        seen = {o.id for o in scenario.obstacles if o.appear_at_step <= step}
        assert (step, seen) in client.scenes, (step, client.scenes)


def test_the_stop_rule_fires_from_the_model_when_the_arm_is_pushed_off_its_plan():
    """SAFE-12 against a perturbed arm: with the simulator's controller 40 % softer than the one
    the corrector plans with, the arm lags its plan and the tube stops segments sooner (fewer
    points executed per correction) than with the true controller, and the episode stays
    outside the buffer. Detours off: a parked detour holds the arm still, where no tube fires."""
    from ikq_sim.corrected import run_corrected
    from ikq_sim.episode import MeasuredEnv
    from ikq_sim.policy.numpy_policy import NumpyPolicy

    stops = {}
    for kp_scale in (1.0, 0.6):
        env = MeasuredEnv(ReachGymEnv(load("middle")))
        obs, _ = env.reset(7)
        controller = env.task.robots[0].part_controllers["right"]
        controller.kp = controller.kp * kp_scale
        controller.kd = 2 * np.sqrt(controller.kp) * task_model.DAMPING_RATIO
        client = LocalCorrector(timeout_s=10.0, overrides={"detour": "off"})
        try:
            stats = run_corrected(env, NumpyPolicy.load(None), client, 7, obs)
        finally:
            client.close()
        stops[kp_scale] = (stats.off_plan / stats.calls, stats.executed_points / stats.calls)
        assert env.min_distance_m >= client.params["buffer_m"], (kp_scale, env.min_distance_m)
    # Measured: stops after 75-82 % of the corrections and 3.6 points per correction with the
    # true controller; 99 % and 1.3 points with the softened one.
    assert stops[0.6][0] > stops[1.0][0] and stops[1.0][1] > 2 * stops[0.6][1], stops


def test_a_reply_without_its_tube_is_not_executed():
    """A reply the loop cannot check the measured arm against (no drift_m_per_rad, as from an
    older corrector, or one too short, NaN or negative, which would let any drift pass) counts
    as rejected: the arm holds."""
    from ikq_sim.correction import NO_TUBE
    from ikq_sim.proto import correction_pb2

    point = {
        "t_s": 0.0,
        "q_rad": [0.0] * 7,
        "qd_rad_s": [0.0] * 7,
        "setpoint_rad": [0.0] * 7,
        "min_distance_m": 0.05,
    }
    reply = {"status": "ok", "points": [point] * 3, "min_distance_m": 0.05}
    assert Correction.from_json(reply).error == NO_TUBE
    assert Correction.from_json({**reply, "drift_m_per_rad": [1.0] * 7}).usable
    for forged in ([1.0] * 6, [1.0] * 6 + [float("nan")], [1.0] * 6 + [-1.0]):
        assert Correction.from_json({**reply, "drift_m_per_rad": forged}).error == NO_TUBE
    msg = correction_pb2.CorrectionReply(status=correction_pb2.CORRECTION_STATUS_OK)
    assert not Correction.from_message(msg).usable


def executed_segment(execution: str):
    """One proposal of `train` corrected and executed with `params.execution`: the reply's
    executed points, and per simulator step the measured joints before it and the arm's action."""
    from ikq_sim.corrected import CorrectedExecution

    env = ReachGymEnv(load("train"))
    env.reset(seed=3)
    sim, step, sent = env.task, env.step, []

    def spy(action):
        sent.append((sim.arm_q().copy(), np.asarray(action)[:7].copy()))
        return step(action)

    env.step = spy
    execution_ = CorrectedExecution(env, LocalCorrector(overrides={"execution": execution}), 7)
    q_start = sim.arm_q().copy()
    execution_.step(np.full(7, 0.2))
    points = execution_.last_reply.points[1 : 1 + len(sent)]
    return points, sent, float(np.abs(sim.arm_q() - q_start).max())


def test_each_point_becomes_the_action_params_execution_says():
    """Issue 38: "setpoint" commands each point's set-point in the controller's units; under
    "paper-unscaled" (Algorithm 1, line 8, read literally) the action is q_c[i] - q_measured in
    radians, so the controller moves 0.05 of it per step and the arm covers a small part of what
    the same plan covers under "setpoint"."""
    moved = {}
    for execution in ("setpoint", "paper-unscaled"):
        points, sent, moved[execution] = executed_segment(execution)
        assert len(sent) >= 3  # the tube may end the segment before its 7 points
        for point, (q_before, action) in zip(points, sent, strict=True):
            if execution == "setpoint":
                want = (point.setpoint_rad - q_before) / task_model.ACTION_SCALE_RAD
            else:
                want = point.q_rad - q_before
            np.testing.assert_allclose(action, np.clip(want, -1.0, 1.0), atol=1e-12)
    assert moved["paper-unscaled"] < 0.2 * moved["setpoint"], moved


def test_an_unknown_execution_is_refused_naming_the_field():
    """By the corrector's merge of the overrides (a client cannot be made with it), by the
    corrector on a request, and by the loop before its first step (a client that lets it by)."""
    import json

    import ikinqp

    from ikq_sim.corrected import CorrectedExecution

    with pytest.raises(ValueError, match="params.execution"):
        LocalCorrector(overrides={"execution": "scaled"})
    q = [0.0] * 7
    params = {**resolved_params(), "execution": "scaled"}
    reply = json.loads(ikinqp.Corrector().correct_json(Request(q, q, q).json(params)))
    assert reply["status"] == "rejected" and "params.execution" in reply["error"], reply
    lenient = CertifyingClient(0.03, shipped_drift())
    lenient.params["execution"] = "scaled"
    with pytest.raises(ValueError, match="params.execution"):
        CorrectedExecution(ReachGymEnv(load("train")), lenient, 7)


def test_a_lagging_step_is_checked_before_it_is_commanded():
    """paper-unscaled's certificate of the executed motion (`LaggedStep`): the arm's state after
    the step, predicted with the corrector's controller model, must keep the buffer and the
    tracking margin. A box where the step ends is refused; the same step with nothing there,
    or holding with the box ahead of the arm's way, is not."""
    import ikinqp

    from ikq_sim.corrected import LaggedStep
    from ikq_sim.detour import arm_controller

    params = resolved_params()
    lagged = LaggedStep(task_model.DEFAULT_ARM, params)
    core = ikinqp.Corrector()
    q, qd = np.asarray(task_model.KINOVA3.initial_q_rad), np.full(7, 0.8)
    setpoint = q + 0.05
    controller = arm_controller(core, params)
    q_next, _ = controller.step(q, qd, setpoint - q)
    now_m, then_m = core.eef_pose(q)[0], core.eef_pose(q_next)[0]  # the eef moves 5.9 cm
    ahead = then_m + 0.5 * (then_m - now_m)
    box = {"id": "ahead", "kind": "box", "center_m": list(ahead), "half_extents_m": [0.005] * 3}
    assert core.clearance(q, [box])[0] > params["buffer_m"]  # clear where the arm is now
    assert not lagged.keeps_clear(q, qd, setpoint, [box])
    assert lagged.keeps_clear(q, qd, setpoint, [])
    assert lagged.keeps_clear(q, np.zeros(7), q, [box])


def test_paper_unscaled_is_refused_where_obstacles_move():
    from ikq_sim.corrected import CorrectedExecution

    client = LocalCorrector(overrides={"execution": "paper-unscaled"})
    with pytest.raises(ValueError, match="params.execution"):
        CorrectedExecution(ReachGymEnv(load("moving-box")), client, 7)


def test_the_proposal_is_clipped_once_where_the_loop_forms_it():
    """The loop clips the policy's step to ±action_clip_rad when it forms q1, and the corrector
    aims at q1 as given (it clips nothing): a step of 1 rad per joint is sent as 0.1 rad with
    that clip, and the corrector's plan ends at what was sent."""
    from ikq_sim.corrected import CorrectedExecution

    client = LocalCorrector(overrides={"action_clip_rad": 0.1, "detour": "off"})
    sent = []
    solve = client.solve

    def spy(request):
        sent.append(request)
        return solve(request)

    client.solve = spy
    env = ReachGymEnv(load("train"))
    env.reset(seed=3)
    q0 = env.task.arm_q().copy()
    CorrectedExecution(env, client, 1).step(np.r_[np.full(4, 1.0), np.full(3, -0.05), 0.0])
    step = np.asarray(sent[0].q1_rad) - q0
    assert np.allclose(step, [0.1] * 4 + [-0.05] * 3, atol=1e-12), step
    import ikinqp

    corrector = ikinqp.Corrector()
    far = corrector.correct(q0, np.zeros(7), q0 + 0.1, obstacles=[], action_clip_rad=0.01)
    moved = np.asarray(far.q_rad)[-1] - q0
    assert np.all(moved > 0.09) and np.all(moved < 0.11), ("aimed at as given, not clipped", moved)
