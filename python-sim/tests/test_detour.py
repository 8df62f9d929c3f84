"""Detours (issue 33, `ikq_sim.detour`): the stall detector fires on a head-on block and not in
free space, the pure pursuit follows a path to its end, the planner's detour around a box is
clear of it, and in the loop with `detour = "imagined"` an arm stopped by a block plans and
follows a detour (on a tuning seed, the corrector certifying every executed point)."""

from __future__ import annotations

from types import SimpleNamespace

import ikinqp
import numpy as np
import pytest

from ikq_sim import detour as dm

Q0 = np.asarray([0.55, 0.3, 0.0, 1.8, 0.0, 1.042, -1.5707963])


def _reply(corrected_steps: int):
    return SimpleNamespace(corrected_steps=corrected_steps)


def _tool_at(q):
    """A stand-in arm whose tool point is its first three joints (m)."""
    return np.asarray(q[:3], dtype=float)


def _blocked(goal):
    """What the stand-in imagination says: the policy wants `goal`, its own way blocked."""
    return dm.Imagined(goal, clearance_m=0.0)


def _detours(plans: list, imagine=lambda q, qd, obstacles: _blocked(q + 0.5)):
    def plan(q, goal, obstacles):
        plans.append((q, goal))
        return SimpleNamespace(why="", waypoints=np.stack([q, goal]))

    return dm.Detours(
        5,
        imagine=imagine,
        plan=plan,
        tool_at=_tool_at,
        buffer_m=0.015,
        moving_m_s=0.05,
        wait_steps=20,
    )


def test_the_detector_fires_on_a_head_on_block_or_sliding_along_it_and_not_in_free_space():
    """Head on: the policy asks the tool for 0.2 m, a limit shapes every reply, the tool moves
    1 % of it; or it slides sideways along the block's face: after `stall_steps` such steps a
    detour is planned from the measured state. Free space (the tool covers half of each ask,
    or no limit is active, or the reply was none) never plans one, nor does a policy that asks
    the tool to stay (turning the wrist, say)."""
    asked = np.full(7, 0.2)
    sideways = np.r_[0.1, -0.1, 0.0, np.zeros(4)]  # perpendicular to what is asked
    zero = np.zeros(7)
    for got in (0.01 * asked, sideways):
        plans: list = []
        blocked = _detours(plans)
        q = Q0.copy()
        for _ in range(5):
            blocked.observe(q, q + asked, q + got, zero, _reply(3), [])
        assert len(plans) == 1 and blocked.active
        assert blocked.stats.started == 1 and blocked.stats.stalled_steps == 1
        np.testing.assert_allclose(plans[0][0], q + got)
    free: list = []
    moving, unlimited, turning = _detours(free), _detours(free), _detours(free)
    wrist = np.r_[np.zeros(6), 0.2]
    for _ in range(50):
        moving.observe(q, q + asked, q + 0.5 * asked, zero, _reply(3), [])
        unlimited.observe(q, q + asked, q + 0.01 * asked, zero, _reply(0), [])
        unlimited.observe(q, q + asked, q, zero, None, [])  # held: no reply says a limit is active
        turning.observe(q, q + wrist, q, zero, _reply(3), [])
    assert free == []
    assert moving.stats.stalled_steps == unlimited.stats.stalled_steps == 0
    assert turning.stats.stalled_steps == 0
    # Stalled, but the policy's own imagined way is clear (nothing to get around): no detour.
    clear = dm.Detours(
        5,
        imagine=lambda q, qd, o: dm.Imagined(q + 0.5, clearance_m=0.05),
        plan=lambda *a: pytest.fail("planned a detour where the way is clear"),
        tool_at=_tool_at,
        buffer_m=0.015,
        moving_m_s=0.05,
        wait_steps=20,
    )
    for _ in range(5):
        clear.observe(q, q + asked, q, zero, _reply(3), [])
    assert clear.stats.reasons == {"free": 1} and not clear.active


def test_a_detour_is_followed_to_its_end_parks_there_and_hands_back_when_the_policy_moves_on():
    plans: list = []
    wants = {"goal": None}
    d = _detours(
        plans,
        imagine=lambda q, qd, o: _blocked(q + 0.5 if wants["goal"] is None else wants["goal"]),
    )
    q = Q0.copy()
    for _ in range(5):
        d.observe(q, q + 0.2, q, np.zeros(7), _reply(1), [])
    end = d.path.waypoints[-1]
    for _ in range(20):
        target = d.proposal(q, q + 0.2)
        assert float(np.abs(target - q).max()) <= dm.LOOKAHEAD_RAD + 1e-12
        q = q + 0.8 * (target - q)
        d.observe(q, target, q, np.zeros(7), _reply(0), [])
        if not d.active:
            break
    assert d.stats.completed == 1 and not d.active
    assert float(np.abs(end - q).max()) <= dm.ARRIVED_RAD
    # parked at the end while the policy, imagined again, still takes the tool there (the
    # arm turned another way there is the same goal) ...
    wants["goal"] = end + np.r_[np.zeros(3), 0.5, 0.5, 0.5, 0.5]
    for _ in range(3 * dm.COOLDOWN_STEPS):
        d.observe(q, end, q, np.zeros(7), _reply(0), [])
    np.testing.assert_array_equal(d.proposal(q, q + 0.2), end)
    # ... here it wants the tool elsewhere: after the cooldown the policy proposes again
    wants["goal"] = end + 0.5
    for _ in range(dm.COOLDOWN_STEPS):
        d.observe(q, end, q, np.zeros(7), _reply(0), [])
    np.testing.assert_array_equal(d.proposal(q, q + 0.2), q + 0.2)


def test_a_detour_stalled_with_the_tool_at_its_end_is_completed_and_one_stalled_short_abandoned():
    """The Panda's own wrist rows keep its last joints a few hundredths of a radian short of a
    path's end, the peg already in the goal's window (panda-middle, tuning seeds 10013, 10015,
    10018): a stall there completes the detour and parks the arm; the policy, back in charge in
    a pose it never saw, took the peg 0.2-0.45 m away. A stall with the tool far from the end
    abandons it. The stand-in's tool point is its first three joints: 0.01 rad short in each
    leaves it 1.7 cm from the end (the wrist ARRIVED_RAD + 0.01 rad short), 0.05 rad 8.7 cm."""
    asked = np.full(7, 0.2)
    for offset, completed in (
        (np.r_[np.full(3, 0.01), np.full(4, dm.ARRIVED_RAD + 0.01)], True),
        (np.r_[np.full(3, 0.05), np.zeros(4)], False),
    ):
        d = _detours([])
        q = Q0.copy()
        for _ in range(5):
            d.observe(q, q + asked, q, np.zeros(7), _reply(1), [])
        end = d.path.waypoints[-1].copy()
        short = end - offset
        assert not d.path.arrived(short)
        for _ in range(5):  # pressing, and not moving
            d.observe(short, d.proposal(short, short + asked), short, np.zeros(7), _reply(2), [])
        assert not d.active
        assert (d.stats.completed, d.stats.abandoned) == ((1, 0) if completed else (0, 1))
        if completed:
            np.testing.assert_array_equal(d.proposal(short, short + asked), end)
        else:
            np.testing.assert_array_equal(d.proposal(short, short + asked), short + asked)


def test_no_detour_goes_around_what_moves_and_one_being_followed_yields_to_it():
    """A person's arm sweeping in (0.4 m/s, a capsule) stalls the arm: the corrector yields to
    it and no detour is planned around where it was, nor until it has stood still for
    `wait_steps` (it may go on). Something never seen moving (a box measured at 0 m/s, or
    slower than `moving_m_s`) is gone around at once; when it moves, the detour ends and the
    policy proposes."""
    plans: list = []
    d = _detours(plans)
    q, asked, zero = Q0.copy(), np.full(7, 0.2), np.zeros(7)
    arm = {"id": "forearm", "a_velocity_m_s": [0.0, -0.4, 0.0], "b_velocity_m_s": [0, -0.4, 0]}
    for _ in range(20):
        d.observe(q, q + asked, q, zero, _reply(3), [arm])
    assert plans == [] and not d.steering and d.stats.stalled_steps > 0
    paused = {**arm, "a_velocity_m_s": [0.0, 0.0, 0.0], "b_velocity_m_s": [0.0, 0.0, 0.0]}
    for _ in range(19):
        d.observe(q, q + asked, q, zero, _reply(3), [paused])
    assert plans == []
    d.observe(q, q + asked, q, zero, _reply(3), [paused])
    assert len(plans) == 1 and d.active
    box = {"id": "red", "velocity_m_s": [0.0, 0.0, 0.0]}
    creeping = {"id": "red", "velocity_m_s": [0.0, 0.04, 0.0]}
    for still in ([box], [creeping]):
        plans.clear()
        d = _detours(plans)
        for _ in range(5):
            d.observe(q, q + asked, q, zero, _reply(3), still)
        assert len(plans) == 1 and d.active
    target = d.proposal(q, q + asked)
    d.observe(q, target, q, zero, _reply(0), [{"id": "red", "velocity_m_s": [0.0, 0.1, 0.0]}])
    assert not d.steering and d.stats.yielded == 1
    np.testing.assert_array_equal(d.proposal(q, q + asked), q + asked)
    assert dm.speed_m_s(arm) == pytest.approx(0.4) and dm.speed_m_s({"id": "fixed"}) is None
    # `moving_m_s` = 0 (as yield_min_speed_m_s = 0 reads): everything reported with a velocity
    # moves, standing or not; what is reported without one is fixed and gone around
    assert dm.moving(box, 0.0) and not dm.moving({"id": "fixed"}, 0.0)


def test_the_planners_detour_around_a_box_in_the_way_keeps_its_clearance():
    c = ikinqp.Corrector()
    goal = Q0.copy()
    goal[0] -= 1.4
    mid = (Q0 + goal) / 2
    eef, _ = c.eef_pose(mid)
    red = {"id": "red", "center_m": eef.tolist(), "half_extents_m": [0.05, 0.06, 0.1]}
    assert c.clearance(mid, [red])[0] < 0  # in the way
    d = c.plan_detour(Q0, goal, [red])
    assert d.why == "" and len(d.waypoints) > 2
    params = c.params()
    for a, b in zip(d.waypoints[:-1], d.waypoints[1:], strict=True):
        for s in np.linspace(0, 1, 60):
            assert c.clearance(a + s * (b - a), [red])[0] >= params["buffer_m"]
    again = c.plan_detour(Q0, goal, [red])
    np.testing.assert_array_equal(again.waypoints, d.waypoints)
    with pytest.raises(ValueError, match=r"goal_rad\[2\]"):
        c.plan_detour(Q0, [0.0, 0.0, np.nan, 0.0, 0.0, 0.0, 0.0], [red])
    with pytest.raises(ValueError, match=r"goal_rad\[0\]: must be in \[-100, 100\] rad"):
        c.plan_detour(Q0, np.r_[1e6, goal[1:]], [red])
    with pytest.raises(ValueError, match="goal_rad: expected 7 values, got 6"):
        c.plan_detour(Q0, goal[:6], [red])
    beyond = goal.copy()
    beyond[1] = 5.0  # past the joint's limit: no path, and the arm is left to the policy
    assert c.plan_detour(Q0, beyond, [red]).why == "goal_invalid"
    with pytest.raises(ValueError, match="params.detour"):
        c.plan_detour(Q0, goal, [red], detour="sideways")


@pytest.fixture(scope="module")
def policy():
    from ikq_sim.policy.load import load_policy

    return load_policy(None)


def test_in_the_loop_a_stalled_arm_plans_and_follows_a_detour_and_every_step_is_corrected(policy):
    """Middle, tuning seed 10001: corrected with detours off the arm stops in front of the red
    block (no success). With `detour = "imagined"` the loop sees the stall, plans a detour,
    follows it to its end and succeeds; no collision, MuJoCo's closest approach above the
    buffer, no uncorrected step. Turning the detector off (no step ever stalled) plans none."""
    from ikq_sim.corrected import LocalCorrector
    from ikq_sim.env.gym_env import ReachGymEnv
    from ikq_sim.env.scenario import load
    from ikq_sim.episode import MeasuredEnv, run_episode

    env = MeasuredEnv(ReachGymEnv(load("middle")))
    on = {"detour": "imagined", "detour_stall_steps": 5}
    off = run_episode(
        env, policy, 0, SEED, "ikinqp-rl", LocalCorrector(overrides={"detour": "off"}), 2
    )
    assert not off.success and not off.collided and off.detours_started == 0
    steered = []

    def trace(**f):
        if f.get("from_detour"):
            steered.append((f["certificate_m"], env.task.arm_q().copy(), f["obstacles"]))

    with_detours = run_episode(
        env, policy, 0, SEED, "ikinqp-rl", LocalCorrector(overrides=on), 2, trace
    )
    assert with_detours.stalled_steps >= 1 and with_detours.detours_completed >= 1, with_detours
    # Every step a detour steered ran a certified point, and the arm where it was measured keeps
    # the buffer by the corrector's exact distance (less the tracking margin it plans with).
    core, params = ikinqp.Corrector(), ikinqp.Corrector().params()
    assert steered
    for certificate_m, q_measured, obstacles in steered:
        assert certificate_m >= params["buffer_m"]
        clearance_m, pair = core.clearance(q_measured, obstacles)
        assert clearance_m >= params["buffer_m"] - params["tracking_margin_m"], pair
    assert with_detours.success
    assert not with_detours.collided and with_detours.min_distance_m >= 0.015
    assert with_detours.uncorrected_steps == 0
    deaf = pytest.MonkeyPatch()
    deaf.setattr(dm, "PROGRESS_MIN", -np.inf)  # the mutation: no step is ever stalled
    try:
        mutated = run_episode(env, policy, 0, SEED, "ikinqp-rl", LocalCorrector(overrides=on), 2)
    finally:
        deaf.undo()
    assert mutated.detours_started == 0 and mutated.stalled_steps == 0
    assert not mutated.success  # what the detector gives


def test_the_imagined_policy_goes_where_the_real_one_goes(policy):
    """From the start of `train` (tuning seed 10000), the policy imagined in the corrector's
    model brings the peg within 1 cm of the goal, and within 1 cm of where the real policy in
    MuJoCo ends. Imagined with the arm arriving at each set-point ("velocity", the model
    before this), the imagined policy never gets within 3 cm: the controller's lag matters."""
    from ikq_sim.corrected import resolved_params
    from ikq_sim.env.gym_env import ReachGymEnv
    from ikq_sim.env.scenario import load
    from ikq_sim.episode import MeasuredEnv, run_episode
    from ikq_sim.task_model import peg_tip_local_m

    env = MeasuredEnv(ReachGymEnv(load("train")))
    real = run_episode(env, policy, 0, 10_000, "baseline")
    assert real.success
    real_tip, goal = env.task.peg_tip_m(), np.asarray(env.task.scenario.goal_m)
    env.reset(10_000)
    q0 = env.task.arm_q()
    core = ikinqp.Corrector()

    def tip(q):
        p, rotation = core.eef_pose(q)
        return p + rotation @ peg_tip_local_m()

    params = resolved_params()
    wants = dm.imagine(policy, core, goal, q0, np.zeros(7), params)
    assert np.linalg.norm(tip(wants.q_rad) - goal) < 0.01
    assert np.linalg.norm(tip(wants.q_rad) - real_tip) < 0.01
    assert wants.clearance_m >= params["buffer_m"]  # nothing in its way in `train`
    naive = dm.imagine(
        policy, core, goal, q0, np.zeros(7), {**params, "tracking_model": "velocity"}
    )
    assert np.linalg.norm(tip(naive.q_rad) - goal) > 0.03


SEED = 10_001  # a tuning seed: evaluation seeds 0-99 are for the tables
