"""The Python module `ikinqp` (services/pyikinqp, built by scripts/setup.sh) against the CLI it
must agree with: `correct_json` answers exactly what `ikq-corrector solve` answers, the typed
`correct` returns the same points as arrays, `fk` and `params` are the CLI's documents, and bad
input raises ValueError naming the field."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import ikinqp  # built into .venv by scripts/setup.sh
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
FIXTURE = REPO / "tests" / "fixtures" / "solve_request.json"


def cli(binary, *args: str, stdin: str | None = None) -> dict:
    out = subprocess.run(
        [str(binary), *args], input=stdin, capture_output=True, text=True, timeout=60
    )
    return json.loads(out.stdout)


def without_time(reply: dict) -> dict:
    return {k: v for k, v in reply.items() if k != "solve_time_us"}


def requests() -> list[str]:
    """The worked example, a contact-rich one (the block moved in front of the arm, a long
    proposal: the solver and shrinks run), one with parameter overrides, a start inside the
    buffer (failsafe), and rejected ones."""
    base = json.loads(FIXTURE.read_text())
    links = ikinqp.Corrector().fk(base["q0_rad"])["links"]
    at = {link["name"]: np.asarray(link["position_m"]) for link in links}
    rich = json.loads(FIXTURE.read_text())
    rich["scene"]["obstacles"][0].update(
        center_m=(at["eef"] + [0.0, -0.15, 0.0]).tolist(), half_extents_m=[0.03, 0.03, 0.03]
    )
    rich["q1_rad"] = (np.asarray(base["q0_rad"]) + [0.2, 0.1, 0, 0, 0, 0, 0]).tolist()
    tuned = dict(base, params={"buffer_m": 0.02, "tracking_model": "velocity", "t1_s": 0.3})
    inside = json.loads(FIXTURE.read_text())
    inside["scene"]["obstacles"][0].update(
        center_m=at["wrist_2"].tolist(), half_extents_m=[0.02, 0.02, 0.02]
    )
    moving = json.loads(json.dumps(rich))
    moving["scene"]["obstacles"][0]["velocity_m_s"] = [0.0, 0.3, 0.0]
    # a forearm beside the gripper coming at it at 0.5 m/s: the arm cannot outrun it, it evades
    evading = json.loads(FIXTURE.read_text())
    e = at["eef"] + [0.0, 0.16, 0.0]
    evading["scene"]["obstacles"] = [
        {
            "id": "hand",
            "kind": "capsule",
            "a_m": (e - [0.1, 0, 0]).tolist(),
            "b_m": (e + [0.1, 0, 0]).tolist(),
            "radius_m": 0.04,
            "a_velocity_m_s": [0.0, -0.5, 0.0],
            "b_velocity_m_s": [0.0, -0.5, 0.0],
        }
    ]
    bad_box = json.loads(FIXTURE.read_text())
    bad_box["scene"]["obstacles"][0]["half_extents_m"] = [0.05, 0.0, 0.1]
    bad_param = dict(base, params={"buffer_m": -1})
    cases = (base, rich, tuned, inside, moving, evading, bad_box, bad_param)
    return (
        [json.dumps(r) for r in cases]
        + [
            "{not json",
            json.dumps(dict(base, q0_rad=[0.0] * 6)),
        ]
        + [json.dumps(r) for r in pose_requests()]
    )


POSE = {"frame": "base", "delta": True, "position_m": [0.0, -0.2, 0.0], "rotation_rad": [0, 0, 0.2]}


def pose_requests() -> list[dict]:
    """Pose proposals (`eef_target`): toward the contact-rich scene's block, in each frame, and
    refused ones (an unknown frame, a NaN position, with q1 as well, with neither)."""
    base = json.loads(FIXTURE.read_text())
    from scipy.spatial.transform import Rotation

    links = ikinqp.Corrector().fk(base["q0_rad"])["links"]
    link = next(link for link in links if link["name"] == "eef")
    eef = np.asarray(link["position_m"])
    w, x, y, z = link["quat_wxyz"]
    here = Rotation.from_quat([x, y, z, w]).as_rotvec().tolist()
    del base["q1_rad"]
    base["scene"]["obstacles"][0].update(
        center_m=(eef + [0.0, -0.15, 0.0]).tolist(), half_extents_m=[0.03, 0.03, 0.03]
    )
    ok = [dict(base, eef_target=dict(POSE, frame=f)) for f in ("world", "base", "eef")]
    # where the end effector is, as a world pose: reached at once
    absolute = dict(base, eef_target={"position_m": eef.tolist(), "rotation_rad": here})
    refused = [
        dict(base, eef_target=dict(POSE, frame="tool")),
        dict(base, eef_target=dict(POSE, position_m=[0.0, None, 0.0])),
        dict(base, eef_target=POSE, q1_rad=base["q0_rad"]),
        base,
    ]
    return [*ok, absolute, *refused]


def test_correct_pose_returns_the_json_answer():
    """`correct_pose` answers what `correct_json` does for the same `eef_target`, with its
    residual; the refused ones raise a ValueError naming the field."""
    c = ikinqp.Corrector()
    reached = set()
    for req in pose_requests()[:4]:
        reply = json.loads(c.correct_json(json.dumps(req)))
        t = req["eef_target"]
        out = c.correct_pose(
            req["q0_rad"],
            req["qd0_rad_s"],
            t["position_m"],
            t["rotation_rad"],
            obstacles=req["scene"]["obstacles"],
            frame=t.get("frame", "world"),
            delta=t.get("delta", False),
        )
        assert out.status == reply["status"]
        np.testing.assert_array_equal(out.q_rad, [p["q_rad"] for p in reply["points"]])
        e = reply["pose_error"]
        assert out.pose_error == (e["position_m"], e["orientation_rad"], e["reached"])
        reached.add(out.pose_error.reached)
        assert out.min_distance_m >= 0.015
    assert reached == {True, False}, "the block stops the first three; the fourth is reached"
    q0 = pose_requests()[0]["q0_rad"]
    with pytest.raises(ValueError, match="eef_target.frame"):
        c.correct_pose(q0, [0.0] * 7, [0.0] * 3, [0.0] * 3, frame="tool")
    with pytest.raises(ValueError, match="eef_target.rotation_rad"):
        c.correct_pose(q0, [0.0] * 7, [0.0] * 3, [4.0, 0, 0])
    with pytest.raises(ValueError, match="q1_rad"):
        c.correct(q0, [0.0] * 7, None)


@pytest.mark.parametrize("request_text", requests())
def test_correct_json_answers_what_the_cli_answers(corrector_bin, request_text):
    ours = json.loads(ikinqp.Corrector().correct_json(request_text))
    theirs = cli(corrector_bin, "solve", stdin=request_text)
    assert without_time(ours) == without_time(theirs)


def test_correct_returns_the_json_answer_as_arrays(corrector_bin):
    c = ikinqp.Corrector()
    statuses, solver_steps = set(), 0
    for text in requests()[:6]:
        req = json.loads(text)
        reply = cli(corrector_bin, "solve", stdin=text)
        out = c.correct(
            np.asarray(req["q0_rad"]),
            req["qd0_rad_s"],
            req["q1_rad"],
            obstacles=req["scene"]["obstacles"],
            **req.get("params", {}),
        )
        statuses.add(out.status)
        solver_steps += out.solver_steps
        assert out.status == reply["status"] and out.target == reply["target"]
        pts = reply["points"]
        assert out.q_rad.shape == (len(pts), c.dof)
        np.testing.assert_array_equal(out.q_rad, [p["q_rad"] for p in pts])
        np.testing.assert_array_equal(out.setpoint_rad, [p["setpoint_rad"] for p in pts])
        np.testing.assert_array_equal(out.qd_rad_s, [p["qd_rad_s"] for p in pts])
        np.testing.assert_array_equal(out.point_min_distance_m, [p["min_distance_m"] for p in pts])
        assert out.min_distance_m == reply["min_distance_m"]
        assert out.closest_pair == reply["closest_pair"]
        assert (out.corrected_steps, out.solver_steps, out.shrinks, out.held_steps) == (
            reply["corrected_steps"],
            reply["solver_steps"],
            reply["shrinks"],
            reply["held_steps"],
        )
        np.testing.assert_array_equal(out.drift_m_per_rad, reply["drift_m_per_rad"])
        distance, pair = c.clearance(req["q0_rad"], req["scene"]["obstacles"])
        assert distance == pts[0]["min_distance_m"] and pair == reply["closest_pair"]
    assert statuses >= {"ok", "failsafe", "evading"}, statuses
    assert solver_steps > 0


def _as_json(doc):
    """A document with its arrays as lists (what the CLI prints)."""
    if isinstance(doc, dict):
        return {k: _as_json(v) for k, v in doc.items()}
    if isinstance(doc, list):
        return [_as_json(v) for v in doc]
    return doc.tolist() if isinstance(doc, np.ndarray) else doc


def test_fk_and_params_are_the_cli_documents(corrector_bin):
    c = ikinqp.Corrector()
    q = [0.55, 0.3, 0.0, 1.8, 0.0, 1.042, -1.5707963]
    fk = c.fk(q)
    assert _as_json(fk) == cli(corrector_bin, "fk", "--q-rad", ",".join(map(str, q)))
    for link in fk["links"]:
        assert link["position_m"].shape == (3,) and link["quat_wxyz"].shape == (4,)
    for shape in fk["shapes"]:
        assert shape["a_m"].shape == shape["b_m"].shape == (3,)
    doc = cli(corrector_bin, "params")
    assert c.params() == doc["defaults"]
    assert c.param_ranges() == {"ranges": doc["ranges"], "also": doc["also"]}
    # a model directory is read like the shipped model; the Panda is the CLI's too
    d = ikinqp.Corrector(REPO / "services" / "ikinqp" / "models" / "kinova3")
    assert d.params() == c.params() and _as_json(d.fk(q)) == _as_json(fk)
    panda = ikinqp.Corrector("panda")
    assert _as_json(panda.fk(q)) == cli(
        corrector_bin, "--model", "panda", "fk", "--q-rad", ",".join(map(str, q))
    )
    assert _as_json(panda.fk(q)) != _as_json(fk)


CART = {"id": "cart", "center_m": [-0.3, 0.4, 1.0], "half_extents_m": [0.05, 0.05, 0.05]}
HAND = {"id": "hand", "kind": "capsule", "a_m": [-0.3, 0.4, 1.0], "b_m": [-0.2, 0.4, 1.0]}
HAND["radius_m"] = 0.04


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda c, q: c.correct(q[:6], [0] * 7, q), "q0_rad"),
        (lambda c, q: c.correct([np.nan, *q[1:]], [0] * 7, q), "q0_rad[0]"),
        (lambda c, q: c.correct(q, [0] * 7, q, buffer_m=-1.0), "params.buffer_m"),
        (lambda c, q: c.correct(q, [0] * 7, q, no_such_param=1), "params.no_such_param"),
        (
            lambda c, q: c.correct(q, [0] * 7, q, yield_min_speed_m_s=np.nan),
            "params.yield_min_speed_m_s",
        ),
        (
            lambda c, q: c.shield(q, [0] * 7, q, obstacle_speed_m_s=np.inf),
            "params.obstacle_speed_m_s",
        ),
        (lambda c, q: c.correct(q, [0] * 7, q, yield_below_steps=201), "params.yield_below_steps"),
        (
            lambda c, q: c.correct(
                q, [0] * 7, q, [{"id": "b", "center_m": [0, 0, 1], "half_extents_m": [0.1, 0, 1]}]
            ),
            "scene.obstacles[0].half_extents_m[1]",
        ),
        (lambda c, q: c.correct(q, [0] * 7, q, [{"id": "b"}]), "obstacles[0]"),
        (
            lambda c, q: c.correct(q, [0] * 7, q, [{**CART, "velocity_m_s": [20.0, 0.0, 0.0]}]),
            "scene.obstacles[0].velocity_m_s",
        ),
        (
            lambda c, q: c.correct(q, [0] * 7, q, [{**CART, "a_velocity_m_s": [0.1, 0.0, 0.0]}]),
            "obstacles[0]: a box needs",
        ),
        (
            lambda c, q: c.correct(q, [0] * 7, q, [{**HAND, "a_velocity_m_s": [0.1, 0.0, 0.0]}]),
            "scene.obstacles[0].b_velocity_m_s",
        ),
        (lambda c, q: c.correct(q, [0] * 7, q, [{**CART, "velocity_m_s": [1]}]), "obstacles[0]"),
        (
            lambda c, q: c.correct(q, [0] * 7, q, [{**CART, "velocity_m_s": [5.0, 0.0, 0.0]}]),
            "scene.obstacles[0].velocity_m_s",  # above the default speed bound, 2 m/s
        ),
        (
            lambda c, q: c.correct(
                q, [0] * 7, q, [{**CART, "velocity_m_s": [5.0, 0.0, 0.0], "max_speed_m_s": 4.0}]
            ),
            "scene.obstacles[0].velocity_m_s",  # above its own
        ),
        (
            lambda c, q: c.correct(
                q, [0] * 7, q, [{**CART, "velocity_m_s": [0.1, 0, 0], "max_accel_m_s2": 200.0}]
            ),
            "scene.obstacles[0].max_accel_m_s2",
        ),
        (
            lambda c, q: c.correct(q, [0] * 7, q, [{**CART, "max_speed_m_s": 1.0}]),
            "scene.obstacles[0].max_speed_m_s",  # a fixed one does not move
        ),
        (lambda c, q: c.correct(q, [0] * 7, q, [CART, CART]), "scene.obstacles[1].id"),
        (
            lambda c, q: c.correct(q, [0] * 7, q, qd1_rad_s=[0.0] * 6 + [np.nan]),
            "params.qd1_rad_s[6]",
        ),
        (lambda c, q: c.correct(q, [0] * 7, q, w_smooth=object()), "params.w_smooth"),
        (lambda c, q: c.correct(q, [0] * 7, q, [CART] * 1000), "scene.obstacles"),
        (lambda c, q: c.clearance([np.inf, *q[1:]]), "q_rad[0]"),
        (lambda c, q: c.fk(q[:3]), "q_rad"),
        (lambda c, q: ikinqp.Corrector("baxter"), "model"),
        (lambda c, q: c.controller().step(q, q[:6], q), "qd_rad_s"),
        (lambda c, q: c.controller().step(q, q, [np.nan] + q[1:]), "setpoint_offset_rad[0]"),
        (lambda c, q: c.controller(tracking_model="ideal"), "params.tracking_model"),
    ],
)
def test_bad_input_raises_a_value_error_naming_the_field(call, field):
    q = [0.55, 0.3, 0.0, 1.8, 0.0, 1.042, -1.5707963]
    with pytest.raises(ValueError) as e:
        call(ikinqp.Corrector(), q)
    assert f"invalid {field}" in str(e.value), str(e.value)


def test_obstacles_as_arrays_ids_as_numbers_or_from_a_generator_give_the_same_answer():
    c = ikinqp.Corrector()
    req = json.loads(requests()[1])
    q0, qd0, q1 = req["q0_rad"], req["qd0_rad_s"], req["q1_rad"]
    plain = req["scene"]["obstacles"]
    assert plain, "the request needs an obstacle"
    as_arrays = [
        {**o, "center_m": np.asarray(o["center_m"]), "half_extents_m": tuple(o["half_extents_m"])}
        for o in plain
    ]
    expected = c.correct(q0, qd0, q1, plain)
    for obstacles in (as_arrays, (dict(o) for o in plain)):
        out = c.correct(np.asarray(q0), np.asarray(qd0), np.asarray(q1), obstacles)
        np.testing.assert_array_equal(out.q_rad, expected.q_rad)
        assert out.closest_pair == expected.closest_pair
    numbered = [{**o, "id": 7} for o in plain]  # the checked conversion makes it "7"
    assert c.correct(q0, qd0, q1, numbered).status == expected.status


def test_a_six_joint_model_directory_corrects_six_joints():
    """The joint count is the model's (services/ikinqp/tests/fixtures/kinova3-six: the Kinova
    with its last joint locked); the answer is the CLI's."""
    six = REPO / "services" / "ikinqp" / "tests" / "fixtures" / "kinova3-six"
    c = ikinqp.Corrector(six)
    assert c.dof == 6 and ikinqp.Corrector().dof == 7
    q0 = [0.55, 0.3, 0.0, 1.8, 0.0, 1.042]
    capsule = {"id": "arm", "kind": "capsule", "a_m": [-0.3, 0.0, 1.2], "b_m": [-0.1, 0.0, 1.2]}
    out = c.correct(q0, [0.0] * 6, [0.35, *q0[1:]], obstacles=[{**capsule, "radius_m": 0.03}])
    assert out.q_rad.shape[1] == 6 and out.drift_m_per_rad.shape == (6,)
    assert out.min_distance_m >= 0.015
    with pytest.raises(ValueError, match="q0_rad: expected 6 values"):
        c.correct([*q0, 0.0], [0.0] * 6, q0)
    request = json.dumps(
        {"q0_rad": q0, "qd0_rad_s": [0.0] * 6, "q1_rad": [0.35, *q0[1:]],
         "scene": {"obstacles": [{**capsule, "radius_m": 0.03}]}}
    )  # fmt: skip
    mine = json.loads(c.correct_json(request))
    assert mine["status"] == out.status and len(mine["points"]) == len(out.t_s)


def test_a_four_joint_model_directory_corrects_four_joints_beside_the_seven_joint_arm():
    """An arm of four joints (services/ikinqp/tests/fixtures/kinova3-four: the Kinova with its
    wrist locked at 0) loads, corrects and is certified; its clearance and its frames are the
    seven-joint arm's with the wrist at 0 (the independent answer)."""
    four = ikinqp.Corrector(REPO / "services" / "ikinqp" / "tests" / "fixtures" / "kinova3-four")
    seven = ikinqp.Corrector()
    assert four.dof == 4
    q0 = [0.55, 0.3, 0.0, 1.8]
    eef = {link["name"]: link["position_m"] for link in four.fk(q0)["links"]}["eef"]
    eef7 = {link["name"]: link["position_m"] for link in seven.fk([*q0, 0, 0, 0])["links"]}["eef"]
    np.testing.assert_allclose(eef, eef7, atol=1e-9)
    # a box 2 cm beside the end effector (the wrist rides on it): the closest pair of both
    box = {"id": "b", "center_m": (eef + [0.0, -0.12, 0.0]).tolist(), "half_extents_m": [0.05] * 3}
    ours, theirs = four.clearance(q0, [box]), seven.clearance([*q0, 0.0, 0.0, 0.0], [box])
    assert ours[1] == theirs[1] == "eef|b" and ours[0] == pytest.approx(theirs[0], abs=1e-9)
    out = four.correct(q0, [0.0] * 4, [0.35, *q0[1:]], obstacles=[box])
    assert out.q_rad.shape[1] == 4 and out.min_distance_m >= 0.015
    for q in out.q_rad:
        assert seven.clearance([*q, 0.0, 0.0, 0.0], [box])[0] >= 0.015


def test_a_prepared_scene_gives_the_answer_of_its_obstacles():
    """`ikinqp.Scene` checks the obstacles once; a correction or a clearance with it is the one
    with the list. A bad obstacle is refused when the scene is made, naming it."""
    c = ikinqp.Corrector()
    for text in requests()[:6]:
        req = json.loads(text)
        obstacles = req["scene"]["obstacles"]
        scene = ikinqp.Scene(obstacles)
        assert len(scene) == len(obstacles)
        args = (req["q0_rad"], req["qd0_rad_s"], req["q1_rad"])
        listed, prepared = c.correct(*args, obstacles), c.correct(*args, scene)
        assert (prepared.status, prepared.target) == (listed.status, listed.target)
        np.testing.assert_array_equal(prepared.setpoint_rad, listed.setpoint_rad)
        np.testing.assert_array_equal(prepared.point_min_distance_m, listed.point_min_distance_m)
        assert c.clearance(req["q0_rad"], scene) == c.clearance(req["q0_rad"], obstacles)
    with pytest.raises(ValueError, match=r"invalid scene.obstacles\[1\].half_extents_m\[2\]"):
        ikinqp.Scene([CART, {**CART, "id": "b", "half_extents_m": [0.1, 0.1, -1.0]}])
    with pytest.raises(ValueError, match=r"invalid obstacles\[0\]"):
        ikinqp.Scene([{"id": "nothing"}])


@pytest.mark.parametrize("wrong", [None, "red", CART])
def test_what_is_not_a_list_of_obstacles_is_a_value_error_naming_obstacles(wrong):
    """None, a string or a single obstacle in place of the list (issue 36: `obstacles=None`
    was a TypeError from inside)."""
    c = ikinqp.Corrector()
    q = np.array([0.55, 0.3, 0.0, 1.8, 0.0, 1.042, -1.5707963])
    for call in (
        lambda: c.correct(q, np.zeros(7), q, wrong),
        lambda: c.clearance(q, wrong),
        lambda: ikinqp.Scene(wrong),
    ):
        with pytest.raises(ValueError, match="invalid obstacles: expected a list of obstacles"):
            call()


def test_joint_vectors_as_lists_contiguous_or_strided_arrays_give_the_same_answer():
    """The extension reads the joint vectors itself (the wrapper passes them as they are): a
    list, a tuple, a float64 array of any strides, and (converted) any other array of numbers
    give the list's answer; anything else is refused, naming the field."""
    c = ikinqp.Corrector()
    req = json.loads(requests()[1])
    obstacles = req["scene"]["obstacles"]
    expected = c.correct(req["q0_rad"], req["qd0_rad_s"], req["q1_rad"], obstacles)
    contiguous = [np.asarray(req[k]) for k in ("q0_rad", "qd0_rad_s", "q1_rad")]
    strided = [np.repeat(v, 2)[::2] for v in contiguous]
    assert not strided[0].flags.c_contiguous
    for args in (contiguous, strided, [tuple(v) for v in contiguous]):
        out = c.correct(*args, obstacles)
        np.testing.assert_array_equal(out.setpoint_rad, expected.setpoint_rad)
    # float32 and int arrays are read by conversion: each value as its float64
    as_f32 = [v.astype(np.float32) for v in contiguous]
    out = c.correct(*as_f32, obstacles)
    widened = c.correct(*[v.astype(np.float64) for v in as_f32], obstacles)
    np.testing.assert_array_equal(out.setpoint_rad, widened.setpoint_rad)
    assert c.clearance(np.zeros(7, dtype=np.int64)) == c.clearance([0.0] * 7)
    assert c.clearance(range(7)) == c.clearance([float(i) for i in range(7)])
    fks = [_as_json(c.fk(q)) for q in (contiguous[0], req["q0_rad"], strided[0])]
    assert fks[0] == fks[1] == fks[2]
    two_d = r"invalid q0_rad: expected one value per joint, got shape \[7, 1\]"
    with pytest.raises(ValueError, match=two_d):
        c.correct(np.zeros((7, 1)), contiguous[1], contiguous[2], obstacles)
    with pytest.raises(ValueError, match="invalid qd0_rad_s: expected a sequence of numbers"):
        c.correct(contiguous[0], b"\x00" * 7, contiguous[2], obstacles)
    with pytest.raises(ValueError, match="invalid q1_rad: expected a sequence of numbers"):
        c.correct(contiguous[0], contiguous[1], "0123456", obstacles)
    with pytest.raises(ValueError, match="invalid q_last_safe_rad: expected 7 values"):
        c.correct(*contiguous, obstacles, q_last_safe=np.zeros(6))
    with pytest.raises(ValueError, match="invalid setpoint_rad: expected a sequence of numbers"):
        c.shield(contiguous[0], contiguous[1], {"a": 1}, obstacles)


def _segment_distance(p, a, b) -> float:
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


def test_planned_against_holds_every_pose_a_moving_obstacle_takes_during_the_step():
    """What the viewer draws as the volume planned against is the corrector's own: every pose
    of a forearm moving at its measured velocity, give or take the acceleration bound in any
    direction, within the step, lies inside it."""
    c = ikinqp.Corrector()
    p = c.params()
    dt, accel = p["dt_s"], p["obstacle_accel_m_s2"]
    rng = np.random.default_rng(7)
    for _ in range(20):
        a0, b0 = rng.uniform(-0.3, 0.3, 3) + [0, 0, 1], rng.uniform(-0.3, 0.3, 3) + [0, 0, 1]
        va, vb = rng.uniform(-0.4, 0.4, 3), rng.uniform(-0.4, 0.4, 3)
        forearm = {
            "id": "forearm",
            "kind": "capsule",
            "a_m": a0.tolist(),
            "b_m": b0.tolist(),
            "radius_m": 0.04,
            "a_velocity_m_s": va.tolist(),
            "b_velocity_m_s": vb.tolist(),
        }
        fixed = {"id": "red", "center_m": [0.0, 0.3, 0.9], "half_extents_m": [0.04, 0.04, 0.06]}
        for k in (0, 4, 9):
            shape, box = c.planned_against([forearm, fixed], k)
            assert box == {
                **fixed,
                "kind": "box",
                "quat_wxyz": [1.0, 0.0, 0.0, 0.0],
                "margin_m": 0.0,
            }
            room = shape["radius_m"] - 0.04
            a, b = np.asarray(shape["a_m"]), np.asarray(shape["b_m"])
            for t in np.linspace(k * dt, (k + 1) * dt, 7):
                for _ in range(5):
                    d = rng.normal(size=(2, 3))
                    d /= np.linalg.norm(d, axis=1, keepdims=True)
                    ends = (
                        a0 + va * t + 0.5 * accel * t * t * d[0],
                        b0 + vb * t + 0.5 * accel * t * t * d[1],
                    )
                    for end in ends:
                        assert _segment_distance(end, a, b) <= room + 1e-12, (k, t)
    for step in (10, -1, 2**70, 1.5):
        with pytest.raises(ValueError, match="step"):
            c.planned_against([forearm], step)
    with pytest.raises(ValueError, match="obstacle_speed_m_s"):
        c.planned_against([forearm], 0, obstacle_speed_m_s=-1.0)


def test_arrays_in_either_byte_order_numpy_scalars_and_huge_scenes_are_read_as_meant():
    """A big-endian float64 array is read by value (it was read as little-endian: q0 became
    about 1e-319 per joint and the reply `ok` for that pose); numpy scalars are numbers; a
    million obstacles are refused by their count before any is converted (7-8 s and 600 MB
    before); duplicate keys in a JSON request's params are refused as duplicate fields are."""
    import time

    c = ikinqp.Corrector()
    q = np.asarray([0.5, 0.25, 0.0, 2.0, 0.0, 1.0, -1.5])
    qd = np.zeros(7)
    native = c.correct(q, qd, q + 0.05)
    swapped = c.correct(q.astype(">f8"), qd.astype(">f8"), (q + 0.05).astype(">f8"))
    np.testing.assert_array_equal(swapped.q_rad, native.q_rad)
    assert c.clearance(q.astype(">f8")) == c.clearance(q)
    assert _as_json(c.fk(q.astype(">f8"))) == _as_json(c.fk(q))
    out = c.correct(q, qd, q + 0.05, w_smooth=np.float32(0.5))
    np.testing.assert_array_equal(out.q_rad, c.correct(q, qd, q + 0.05, w_smooth=0.5).q_rad)
    t0 = time.monotonic()
    with pytest.raises(ValueError, match=r"at most 256 obstacles, got 1000000"):
        c.correct(q, qd, q, [CART] * 1_000_000)
    assert time.monotonic() - t0 < 1.0
    text = json.dumps({"q0_rad": q.tolist(), "qd0_rad_s": qd.tolist(), "q1_rad": q.tolist()})
    twice = text[:-1] + ', "params": {"w_smooth": 0.1, "w_smooth": 0.2}}'
    reply = json.loads(c.correct_json(twice))
    assert reply["status"] == "rejected" and "duplicate field `w_smooth`" in reply["error"]
    long_center = json.loads(FIXTURE.read_text())
    long_center["scene"]["obstacles"][0]["center_m"] = [0.0, 0.5, 1.5, 3.0]
    reply = json.loads(c.correct_json(json.dumps(long_center)))
    assert reply["error"] == "invalid scene.obstacles[0].center_m: too many values"


def test_a_start_that_cannot_stop_inside_a_limit_says_which_joint():
    """SAFE-2: 0.02 rad inside joint 1's limit at 0.99 rad/s the arm cannot stop inside it: the
    points end before it (`truncated`) and `stopped_by` names the joint."""
    c = ikinqp.Corrector()
    q = np.asarray([2 * np.pi - 0.02, 0.25, 0.0, 2.0, 0.0, 1.0, -1.5])
    qd = np.zeros(7)
    qd[0] = 0.99
    out = c.correct(q, qd, q + 0.1)
    assert out.status == "truncated"
    assert out.stopped_by == "joint Actuator1 upper limit"
    assert out.q_rad[:, 0].max() <= 2 * np.pi
    assert c.correct(q, np.zeros(7), q).stopped_by == ""


def test_the_controller_is_the_one_the_corrector_plans_with():
    """`Corrector.controller().step` moves the arm as the corrector's plan says it moves: from
    a corrected point's state, the point's set-point takes the arm to the next point."""
    c = ikinqp.Corrector()
    q0 = np.asarray([0.55, 0.3, 0.0, 1.8, 0.0, 1.042, -1.5707963])
    reply = c.correct(q0, np.zeros(7), q0 + 0.1, tracking_model="pd")
    controller = c.controller(tracking_model="pd")
    for k in range(3):
        q, qd = reply.q_rad[k], reply.qd_rad_s[k]
        q1, qd1 = controller.step(q, qd, reply.setpoint_rad[k + 1] - q)
        np.testing.assert_allclose(q1, reply.q_rad[k + 1], atol=1e-9)
        np.testing.assert_allclose(qd1, reply.qd_rad_s[k + 1], atol=1e-9)


def test_the_cell_is_its_own_file_and_another_cell_puts_the_arm_among_other_bodies(tmp_path):
    """The fixed bodies are the model's cell file (`<model>.cell.json`, docs/corrector.md); a
    cell given in its place is what the corrector keeps clear of: without the table the arm
    may go where the table was, a box of the cell is the closest pair, and a cell that makes a
    failsafe preset unsafe is refused, naming it."""
    model = REPO / "services" / "ikinqp" / "models" / "kinova3"
    shipped = json.loads((model / "kinova3_peg.cell.json").read_text())
    assert [b["id"] for b in shipped["environment"]][0] == "table"
    assert "environment" not in json.loads((model / "kinova3_peg.scene.json").read_text())
    q = [0.55, 0.3, 0.0, 1.8, 0.0, 1.042, -1.5707963]
    default = ikinqp.Corrector()
    assert default.clearance(q) == ikinqp.Corrector(model).clearance(q)
    bare = tmp_path / "bare.cell.json"
    bare.write_text(json.dumps({"about": "no fixed bodies", "environment": []}))
    assert ikinqp.Corrector(cell=bare).clearance(q)[0] >= default.clearance(q)[0]
    eef = {link["name"]: link["position_m"] for link in default.fk(q)["links"]}["eef"]
    near = {"id": "shelf", "center_m": (eef + [0.13, 0.0, 0.0]).tolist(),
            "half_extents_m": [0.05] * 3, "quat_wxyz": [1.0, 0.0, 0.0, 0.0]}  # fmt: skip
    shelf = tmp_path / "shelf.cell.json"
    shelf.write_text(json.dumps({"environment": [*shipped["environment"], near]}))
    distance, pair = ikinqp.Corrector(cell=shelf).clearance(q)
    assert "shelf" in pair and distance < default.clearance(q)[0]
    preset = json.loads((model / "kinova3_peg.scene.json").read_text())
    left = preset["failsafe"]["presets_rad"]["left"]
    at = {link["name"]: link["position_m"] for link in default.fk(left)["links"]}["eef"]
    blocking = tmp_path / "blocking.cell.json"
    blocking.write_text(json.dumps({"environment": [
        {"id": "post", "center_m": at.tolist(), "half_extents_m": [0.05] * 3,
         "quat_wxyz": [1.0, 0.0, 0.0, 0.0]}]}))  # fmt: skip
    with pytest.raises(ValueError, match="failsafe preset left"):
        ikinqp.Corrector(cell=blocking)
    with pytest.raises(ValueError, match="invalid cell"):
        ikinqp.Corrector(cell=tmp_path / "missing.json")
