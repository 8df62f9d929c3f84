"""Any robosuite arm (issue 36): the arm derived from robosuite's MJCF, the exporter's
automatic choices (poses, capsules, joint ranges) and the IIWA's model, which nobody
hand-wrote. The model checks against MuJoCo (FK, capsules, staleness) run for every shipped arm
in test_robot_model.py; the IIWA's corrected random walk in test_arms.py."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from ikq_sim import arms, robosuite_arms, task_model
from ikq_sim.export import robot_model as exporter


def test_the_derived_chain_is_the_one_written_by_hand():
    """The Kinova and the Panda are written by hand (task_model); derived from robosuite's MJCF
    they have the same joints, bodies and peg-finger contact rule."""
    for hand in (task_model.KINOVA3, task_model.PANDA):
        derived = robosuite_arms.derive(hand.robot)
        assert derived.joints == hand.joints
        assert derived.bodies == hand.bodies
        assert derived.gripper == hand.gripper
        assert derived.peg_finger_pairs == hand.peg_finger_pairs
        assert derived.contact_excludes == hand.contact_excludes


def test_a_derived_arm_plans_at_the_controllers_reach():
    arm = robosuite_arms.derive("iiwa")  # any case
    assert arm.name == "iiwa" and arm.robot == "IIWA"
    assert arm.joints == tuple(f"joint_{i}" for i in range(1, 8))
    assert arm.links[0] == "fixed_base_link" and arm.links[-1] == "eef"
    assert arm.velocity_limits_rad_s == (task_model.CONTROLLER_REACH_RAD_S,) * 7


@pytest.mark.parametrize(
    ("name", "gripper", "message"),
    [
        ("R2D2", None, "not one of robosuite's single arms"),
        ("IIWA", "Hook", "gripper 'Hook' is not one of robosuite's grippers"),
    ],
)
def test_bad_names_are_refused_naming_them(name, gripper, message):
    with pytest.raises(robosuite_arms.ArmError, match=message):
        robosuite_arms.derive(name, gripper)


def test_an_arm_without_a_model_is_named_with_the_known_ones():
    with pytest.raises(
        ValueError, match=r"robot 'baxter' is not one of \['iiwa', 'jaco', 'kinova3'"
    ):
        arms.arm("baxter")


def test_round_geoms_are_enclosed_by_their_points():
    """The exporter encloses cylinders, spheres and capsules by points whose convex hull holds
    the shape (every face at least the radius from the centre)."""
    ball = ConvexHull(exporter.circumscribed_sphere(1.0))
    assert (-ball.equations[:, -1]).min() >= 1.0
    circle = ConvexHull(exporter.circumscribed_circle(1.0))
    assert (-circle.equations[:, -1]).min() >= 1.0 - 1e-12


def box(lo, hi) -> np.ndarray:
    return np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )


def test_the_tightest_capsules_hold_every_hull_whole():
    """An elbow (two tubes at a right angle, the Panda's links' kind): two capsules far smaller
    than one, and every point of both boxes, not only their corners, lies in one of them."""
    hulls = [box((0, -0.02, -0.02), (0.2, 0.02, 0.02)), box((-0.02, 0, -0.02), (0.02, 0.2, 0.02))]
    one = exporter.fit_capsule(np.concatenate(hulls), exporter.ENCLOSE_MARGIN_M)
    caps = exporter.tightest(hulls, one)
    assert len(caps) >= 2
    volume = sum(exporter.capsule_volume(*c) for c in caps)
    assert volume < exporter.AUTO_SPLIT_VOLUME_RATIO * exporter.capsule_volume(*one)
    rng = np.random.default_rng(0)
    for h in hulls:
        inside = rng.uniform(h.min(axis=0), h.max(axis=0), (1000, 3))
        held = np.zeros(len(inside), dtype=bool)
        for c in caps:
            held |= [exporter.capsule_encloses(*c, p[None]) for p in inside]
        assert held.all()


def test_a_straight_tube_stays_one_capsule():
    hull = box((0, -0.02, -0.02), (0.3, 0.02, 0.02))
    one = exporter.fit_capsule(hull, exporter.ENCLOSE_MARGIN_M)
    assert len(exporter.tightest([hull], one)) == 1


@pytest.fixture(scope="module")
def iiwa_srdf() -> str:
    return (task_model.MODELS_DIR / "iiwa" / "iiwa_peg.srdf").read_text()


def test_the_iiwa_wrist_is_kept_apart_by_a_narrowed_range_found_on_mujoco(iiwa_srdf):
    """Its link_5 and link_7 touch when joint 6 folds, and their capsules overlap at the task's
    poses: the exporter narrows joint 6 to where MuJoCo's meshes stay the buffer apart, and the
    corrector's model has that range."""
    import ikinqp

    assert 'link1="link_5" link2="link_7" reason="NarrowedRange"' in iiwa_srdf
    core = ikinqp.Corrector("iiwa")
    scene = arms.arm("iiwa")
    assert core.dof == 7
    q = np.asarray(scene.initial_q_rad)
    clear_m, pair = core.clearance(q, [])
    assert clear_m >= core.params()["buffer_m"], pair


def test_a_six_joint_arm_observes_and_acts_with_its_own_joint_count():
    """The UR5e (6 joints): observation 2n + 13 = 25, action n + 1 = 7, in the gym view and in
    the policy check (a 7-joint policy's action is refused)."""
    from ikq_sim.env.gym_env import ReachGymEnv
    from ikq_sim.env.scenario import load
    from ikq_sim.policy.load import CheckedPolicy, PolicyError, task_dims

    env = ReachGymEnv(load("ur5e-train"))
    obs, _ = env.reset(seed=0)
    assert env.observation_space.shape == obs.shape == (25,)
    assert env.action_space.shape == (7,)
    assert task_dims("ur5e") == (25, 7)

    class Seven:
        def act(self, obs):
            return np.zeros(8)

    with pytest.raises(PolicyError, match=r"the task's action has shape \(7,\)"):
        CheckedPolicy(Seven(), "seven", 7).act(obs)


@pytest.mark.parametrize("name", ["jaco", "xarm7"])
def test_a_pair_in_contact_by_construction_is_not_checked_and_not_measured(name):
    """The Jaco's link 6 and palm (0.13 mm apart) and the xArm's link 6 and gripper base
    (overlapping): "Always" in the SRDF, their bodies' contacts excluded in the task's MuJoCo
    model, left out of MuJoCo's closest distance; every other pair is still measured."""
    import mujoco

    from ikq_sim.env.gym_env import ReachGymEnv
    from ikq_sim.env.scenario import load

    srdf = (task_model.MODELS_DIR / name / f"{name}_peg.srdf").read_text()
    assert srdf.count('reason="Always"') == 1
    arm = arms.arm(name)
    excluded = [p for p in arm.contact_excludes if p[1].startswith(task_model.GRIPPER_PREFIX)]
    assert len(excluded) == 1
    task = ReachGymEnv(load(f"{name}-middle")).unwrapped.task
    m = task.mj_model
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in excluded[0]]
    signatures = set(m.exclude_signature[: m.nexclude].tolist())
    assert (ids[0] << 16) + ids[1] in signatures or (ids[1] << 16) + ids[0] in signatures
    d, pair = task.min_distance_m()
    assert d > 0.015 and not task.monitor.collided, (d, pair)
    assert len(task.scene_geoms.self_pairs) > 0  # the other self pairs are measured


def test_a_pair_too_close_for_its_capsules_is_fitted_finer_before_it_is_left_unchecked():
    """`classify_pairs`: a pair that touches in the samples (MuJoCo 2.8 cm at its closest) but
    whose capsules are inside the buffer at a task pose is `NeverTouch` (not checked) with the
    capsules it has; given `refine`, its links are fitted finer first, and where the finer
    capsules keep the buffer it is checked as any other. The xArm 7's base and link 2 ship
    checked this way."""
    links = ["base", "link1", "link2"]
    coarse = [[], [], [(np.zeros(3), np.array([0.0, 0.0, 0.1]), 0.05)]]
    coarse[0] = [(np.array([0.06, 0.0, 0.0]), np.array([0.06, 0.0, 0.1]), 0.005)]
    fine = [coarse[0], [], [(np.zeros(3), np.array([0.0, 0.0, 0.1]), 0.03)]]

    def sampled():
        return {(0, 2): 0.028, (0, 1): 0.5, (1, 2): 0.5}, {}

    asked = []

    def refine(which):
        asked.append(set(which))
        return [fine]

    as_is = exporter.classify_pairs(sampled(), links, [{}, {}], [coarse])
    refined = exporter.classify_pairs(sampled(), links, [{}, {}], [coarse], refine=refine)
    assert ("base", "link2") in as_is[2] and ("base", "link2") not in as_is[0]
    assert asked == [{0, 2}]
    assert ("base", "link2") in refined[0] and not refined[2]
    srdf = (task_model.MODELS_DIR / "xarm7" / "xarm7_peg.srdf").read_text()
    assert 'reason="NeverTouch"' not in srdf and 'link1="base" link2="link2"' not in srdf
