"""The services one by one, across processes: scene versions, registry restarts, bad input."""

from __future__ import annotations

import math
import subprocess

import pytest
from ikq_sim import keys
from ikq_sim.correction import Request, Status
from ikq_sim.proto import correction_pb2, error_pb2, jobs_pb2, params_pb2, scene_pb2
from ikq_sim.remote import ServiceError, World, ZenohCorrector, query

Q0 = [0.55, 0.3, 0.0, 1.8, 0.0, 1.042, -1.5707963]  # the shipped scenarios' start


def request(q1_delta=0.05, **kw) -> Request:
    return Request(Q0, [0.0] * 7, [q + q1_delta for q in Q0], **kw)


def box(id_, center, half=(0.05, 0.05, 0.05)) -> dict:
    return {"id": id_, "center_m": list(center), "half_extents_m": list(half)}


def raw_correct(session, msg_bytes: bytes):
    return query(session, keys.correct(), msg_bytes, correction_pb2.CorrectionReply, 5.0)


def eef_position(session) -> list[float]:
    """Where the end effector is at Q0, from the corrector's FK CLI."""
    import json
    import subprocess

    from conftest import BIN_DIR

    out = subprocess.run(
        [str(BIN_DIR / "ikq-corrector"), "fk", "--q-rad", ",".join(map(str, Q0))],
        capture_output=True,
        text=True,
        check=True,
    )
    links = {link["name"]: link for link in json.loads(out.stdout)["links"]}
    return links["eef"]["position_m"]


def test_a_registry_update_between_two_corrections_is_honoured_by_the_next(system):
    system.registry()
    system.corrector()
    s = system.session
    world = World(s, "w-update")
    client = ZenohCorrector(s, world, timeout_s=5.0)
    far = [box("far", (0.6, 0.5, 0.85))]
    first = client.solve(request(obstacles=far))
    assert first.status is Status.OK and "far" not in first.closest_pair
    v1 = first.scene_version
    x, y, z = eef_position(s)
    # 1.8 cm below the peg tip (the peg reaches 0.09 m + its 0.012 m radius below the eef).
    near = far + [box("probe", (x, y, z - 0.102 - 0.018 - 0.03), (0.06, 0.06, 0.03))]
    second = client.solve(request(obstacles=near))
    v2 = second.scene_version
    assert v2 > v1
    assert "probe" in second.closest_pair, second.closest_pair
    assert second.min_distance_m < first.min_distance_m
    # Asking with the old version now is refused: never answered from an older scene.
    stale = correction_pb2.CorrectionRequest(
        world="w-update", scene_version=v1, q0_rad=Q0, qd0_rad_s=[0.0] * 7, q1_rad=Q0
    )
    with pytest.raises(ServiceError) as e:
        raw_correct(s, stale.SerializeToString())
    assert e.value.code == error_pb2.ERROR_CODE_SCENE_VERSION_MISMATCH


def snapshot(session, world):
    return query(session, keys.scene_snapshot(world), b"", scene_pb2.Scene, 5.0)


def test_a_restarted_registry_never_serves_an_empty_scene(system, tmp_path):
    s = system.session
    system.registry()
    system.corrector()
    world = World(s, "w-restart")
    client = ZenohCorrector(s, world, timeout_s=5.0)
    obstacles = [box("red", (-0.225, 0.0, 0.9), (0.05, 0.06, 0.1))]
    v1 = client.solve(request(obstacles=obstacles)).scene_version
    # In memory: a restarted registry does not know the world; it says so, typed.
    system.kill("registry")
    system.registry()
    with pytest.raises(ServiceError) as e:
        snapshot(s, "w-restart")
    assert e.value.code == error_pb2.ERROR_CODE_UNKNOWN_WORLD
    # A corrector that lost its cache too: the worker publishes again and goes on, at a
    # version newer than any the lost registry stamped.
    system.kill("corrector")
    system.corrector()
    reply = client.solve(request(obstacles=obstacles))
    assert reply.status is Status.OK and reply.scene_version > v1
    assert [o.id for o in snapshot(s, "w-restart").obstacles] == ["red"]
    # With a state file, a restarted registry serves exactly what it had.
    system.kill("registry")
    state = tmp_path / "state.json"
    system.registry("--state-file", str(state))
    v3 = World(s, "w-persist").sync(obstacles)
    system.kill("registry")
    system.registry("--state-file", str(state))
    again = snapshot(s, "w-persist")
    assert again.version == v3 and [o.id for o in again.obstacles] == ["red"]
    # Edited by hand into another valid scene (the block moved from x = -0.225 to +0.225): the
    # registry refuses to start, naming the file and the offset, and leaves the file as found.
    from conftest import BIN_DIR

    system.kill("registry")
    data = bytearray(state.read_bytes())
    at = data.index(b'"center_m":[-0.225') + len(b'"center_m":[')
    data[at : at + 1] = b" "
    state.write_bytes(bytes(data))
    refused = subprocess.run(
        [str(BIN_DIR / "ikq-registry"), "--state-file", str(state)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert refused.returncode != 0, refused.stderr
    assert f"corrupt file {state} at byte" in refused.stderr, refused.stderr
    assert state.read_bytes() == bytes(data)


def expect_error(session, key, payload, reply_type, code, field=None):
    with pytest.raises(ServiceError) as e:
        query(session, key, payload, reply_type, 5.0)
    assert e.value.code == code, str(e.value)
    if field is not None:
        assert e.value.field == field, str(e.value)


def test_bad_input_gets_typed_errors_and_the_services_keep_serving(system, tmp_path):
    from conftest import write_experiment

    s = system.session
    system.registry()
    system.corrector()
    exp = write_experiment(tmp_path / "e.toml", name="bad", episodes=1, scenarios=["middle"])
    system.orchestrator(exp, "bad", tmp_path / "out")
    good_world = World(s, "w-good")
    version = good_world.sync([])
    E = error_pb2

    def corr(**kw):
        base = dict(
            world="w-good",
            scene_version=version,
            q0_rad=Q0,
            qd0_rad_s=[0.0] * 7,
            q1_rad=Q0,
        )
        base.update(kw)
        return correction_pb2.CorrectionRequest(**base).SerializeToString()

    reply_type = correction_pb2.CorrectionReply
    expect_error(s, keys.correct(), b"\xff\xffnot protobuf", reply_type, E.ERROR_CODE_MALFORMED)
    nan_q = list(Q0)
    nan_q[2] = math.nan
    expect_error(
        s,
        keys.correct(),
        corr(q0_rad=nan_q),
        reply_type,
        E.ERROR_CODE_INVALID_ARGUMENT,
        "q0_rad[2]",
    )
    expect_error(
        s,
        keys.correct(),
        corr(q1_rad=Q0[:6]),
        reply_type,
        E.ERROR_CODE_INVALID_ARGUMENT,
        "q1_rad",
    )
    inf_qd = [0.0] * 6 + [math.inf]
    expect_error(
        s,
        keys.correct(),
        corr(qd0_rad_s=inf_qd),
        reply_type,
        E.ERROR_CODE_INVALID_ARGUMENT,
        "qd0_rad_s[6]",
    )
    expect_error(s, keys.correct(), corr(world="nobody"), reply_type, E.ERROR_CODE_UNKNOWN_WORLD)
    expect_error(
        s,
        keys.correct(),
        corr(scene_version=0),
        reply_type,
        E.ERROR_CODE_INVALID_ARGUMENT,
        "scene_version",
    )
    bad_params = params_pb2.CorrectorParams(dt_s=-1.0)
    expect_error(
        s,
        keys.correct(),
        corr(params=bad_params),
        reply_type,
        E.ERROR_CODE_INVALID_ARGUMENT,
    )

    upd = keys.scene_update("w-good")
    expect_error(s, upd, b"\x0a\xff", scene_pb2.Scene, E.ERROR_CODE_MALFORMED)
    flat = scene_pb2.SceneUpdate(
        upsert=[scene_pb2.Obstacle(id="flat", center_m=[0, 0, 1], half_extents_m=[0.1, 0.0, 0.1])]
    )
    expect_error(s, upd, flat.SerializeToString(), scene_pb2.Scene, E.ERROR_CODE_INVALID_ARGUMENT)
    nan_box = scene_pb2.SceneUpdate(
        upsert=[
            scene_pb2.Obstacle(id="nan", center_m=[0, math.nan, 1], half_extents_m=[0.1, 0.1, 0.1])
        ]
    )
    expect_error(
        s,
        upd,
        nan_box.SerializeToString(),
        scene_pb2.Scene,
        E.ERROR_CODE_INVALID_ARGUMENT,
        "upsert[0].center_m[1]",
    )
    expect_error(
        s,
        keys.scene_snapshot("nobody"),
        b"",
        scene_pb2.Scene,
        E.ERROR_CODE_UNKNOWN_WORLD,
    )

    expect_error(
        s, keys.job_lease("bad", "x"), b"\xff", jobs_pb2.LeaseReply, E.ERROR_CODE_MALFORMED
    )
    renew = jobs_pb2.RenewRequest(lease_id="nope", worker_id="x").SerializeToString()
    expect_error(
        s, keys.job_renew("bad", "x"), renew, jobs_pb2.RenewReply, E.ERROR_CODE_UNKNOWN_LEASE
    )
    result = jobs_pb2.JobResult(job_id="nope", worker_id="x", episode=jobs_pb2.EpisodeResult())
    expect_error(
        s,
        keys.job_result("bad", "x"),
        result.SerializeToString(),
        jobs_pb2.ResultAck,
        E.ERROR_CODE_INVALID_ARGUMENT,
        "job_id",
    )

    # Everyone is still up and serving.
    assert all(p.poll() is None for p in system.procs.values())
    ok = raw_correct(s, corr())
    assert ok.status == correction_pb2.CORRECTION_STATUS_OK and len(ok.points) == 11
    assert snapshot(s, "w-good").version == version
    lease = query(
        s,
        keys.job_lease("bad", "t"),
        jobs_pb2.LeaseRequest(worker_id="t").SerializeToString(),
        jobs_pb2.LeaseReply,
        5.0,
    )
    assert lease.WhichOneof("outcome") == "lease"


def test_one_service_corrects_arms_of_six_and_seven_joints_with_capsule_obstacles(system):
    """`serve --model kinova3 --model DIR`: each request names its robot and gets answers of
    that robot's joint count; a request of the other count is refused naming the field."""
    from conftest import REPO

    six = REPO / "services" / "ikinqp" / "tests" / "fixtures" / "kinova3-six"
    system.registry()
    system.corrector("--model", "kinova3", "--model", str(six))
    s = system.session
    client = ZenohCorrector(s, World(s, "w-six"), timeout_s=5.0)
    forearm = {"id": "forearm", "kind": "capsule", "a_m": [0.3, 0.4, 1.0], "b_m": [0.5, 0.4, 1.0]}
    scene = [{**forearm, "radius_m": 0.04}]
    q0 = Q0[:6]
    reply = client.solve(
        Request(q0, [0.0] * 6, [q + 0.05 for q in q0], obstacles=scene, robot="kinova3-six")
    )
    assert reply.status is Status.OK, reply
    assert all(len(p.q_rad) == 6 for p in reply.points) and len(reply.drift_m_per_rad) == 6
    seven = client.solve(request(obstacles=scene))
    assert seven.status is Status.OK and all(len(p.q_rad) == 7 for p in seven.points)
    wrong = client.solve(request(obstacles=scene, robot="kinova3-six"))
    assert wrong.status is Status.REJECTED and "q0_rad" in wrong.error, wrong


def test_a_moving_obstacle_reaches_the_corrector_with_its_velocity(system):
    """SAFE-14 across processes: a forearm coming at the gripper at 0.5 m/s, published through
    the registry with its ends' velocities, makes the service evade, exactly as the library in
    process answers the same request; standing there, it does not."""
    import json

    import ikinqp
    import numpy as np

    system.registry()
    system.corrector()
    s = system.session
    client = ZenohCorrector(s, World(s, "w-moving"), timeout_s=5.0)
    eef = next(
        np.asarray(link["position_m"])
        for link in ikinqp.Corrector().fk(Q0)["links"]
        if link["name"] == "eef"
    )
    e = eef + [0.0, 0.16, 0.0]
    still = {
        "id": "hand",
        "kind": "capsule",
        "a_m": (e - [0.1, 0.0, 0.0]).tolist(),
        "b_m": (e + [0.1, 0.0, 0.0]).tolist(),
        "radius_m": 0.04,
    }
    coming = {**still, "a_velocity_m_s": [0.0, -0.5, 0.0], "b_velocity_m_s": [0.0, -0.5, 0.0]}
    for hand, evades in ((coming, True), (still, False)):
        req = request(obstacles=[hand])
        reply = client.solve(req)
        assert (reply.status is Status.EVADING) is evades, reply
        local = json.loads(ikinqp.Corrector().correct_json(req.json(ikinqp.Corrector().params())))
        assert reply.status.value == local["status"]
        for ours, theirs in zip(reply.points, local["points"], strict=True):
            np.testing.assert_array_equal(ours.q_rad, theirs["q_rad"])


def test_a_pose_proposal_is_answered_by_the_service_as_in_process(system):
    """A proposal as a pose of the end effector (`eef_target`) over Zenoh: the service solves
    its inverse kinematics inside the QP and answers exactly what the library in process answers,
    its residual included; a bad frame is refused naming the field."""
    import json

    import ikinqp
    import numpy as np
    from ikq_sim.correction import EefTarget

    system.registry()
    system.corrector()
    s = system.session
    client = ZenohCorrector(s, World(s, "w-pose"), timeout_s=5.0)
    target = EefTarget([0.02, -0.03, 0.01], [0.0, 0.0, 0.1], frame="base", delta=True)
    req = Request(Q0, [0.0] * 7, None, obstacles=[box("far", (0.6, 0.5, 0.85))], eef_target=target)
    reply = client.solve(req)
    assert reply.status is Status.OK, reply
    local = json.loads(ikinqp.Corrector().correct_json(req.json(ikinqp.Corrector().params())))
    e = local["pose_error"]
    assert reply.pose_error == (e["position_m"], e["orientation_rad"], e["reached"])
    for ours, theirs in zip(reply.points, local["points"], strict=True):
        np.testing.assert_array_equal(ours.q_rad, theirs["q_rad"])
    bad = Request(Q0, [0.0] * 7, None, eef_target=EefTarget([0.0] * 3, [0.0] * 3, frame="tool"))
    refused = client.solve(bad)
    assert refused.status is Status.REJECTED and "eef_target.frame" in refused.error, refused
