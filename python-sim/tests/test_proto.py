"""The Python side of the one schema: the key catalogue and the wire format agree with Rust."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ikq_sim import keys
from ikq_sim.proto import correction_pb2

PROTO = Path(__file__).resolve().parents[2] / "proto"


def call(expr: str) -> str:
    name, args = expr.rstrip(")").split("(")
    return getattr(keys, name)(*[a for a in args.split(",") if a])


def test_keys_match_the_golden_file_shared_with_rust():
    golden = json.loads((PROTO / "keys.golden.json").read_text())["keys"]
    for expr, key in golden.items():
        assert call(expr) == key, expr
    public = {n for n in dir(keys) if not n.startswith("_") and callable(getattr(keys, n))}
    builders = public - {"check_chunk"}
    assert builders == {e.split("(")[0] for e in golden}, "a key builder is missing from the file"


@pytest.mark.parametrize("bad", ["", "a/b", "*", "w$1", "a?", "x#", "é", "x" * 129])
def test_names_that_are_not_one_chunk_are_refused(bad):
    with pytest.raises(ValueError):
        keys.scene_update(bad)
    with pytest.raises(ValueError):
        keys.trace("run", bad)


def test_rust_encoded_request_decodes_and_reencodes_identically():
    data = (PROTO / "testdata" / "correction_request.binpb").read_bytes()
    msg = correction_pb2.CorrectionRequest.FromString(data)
    assert msg.world == "golden-world"
    assert msg.scene_version == 1_765_756_800_000_001
    assert list(msg.q0_rad) == [0.55, 0.3, 0.0, 1.8, 0.0, 1.042, -1.25]
    assert msg.qd0_rad_s[6] == 1e-3
    assert not msg.q_last_safe_rad
    assert msg.robot == "panda"
    assert msg.params.HasField("buffer_m") and msg.params.buffer_m == 0.015
    assert msg.params.interpolate and msg.params.max_shrinks == 4
    assert not msg.params.HasField("dt_s")
    assert msg.SerializeToString(deterministic=True) == data


def test_worker_software_fits_the_orchestrators_bounds_and_names_the_policy(tmp_path):
    from ikq_sim.policy.load import load_policy
    from ikq_sim.policy.numpy_policy import NumpyPolicy
    from ikq_sim.provenance import policy_sha256, software

    policy = NumpyPolicy.load()
    sw = software(load_policy(None))
    assert sw["policy"] == "the shipped policy"
    # services/orchestrator/src/jobs.rs: MAX_SOFTWARE_ENTRIES / _NAME_BYTES / _VALUE_BYTES.
    assert len(sw) <= 32
    assert all(0 < len(k.encode()) <= 64 and len(v.encode()) <= 128 for k, v in sw.items())
    assert sw["robosuite"] and sw["mujoco"] and sw["python"]
    # The digest is of the weights, not the file: a copy elsewhere has the same one, a changed
    # weight another.
    policy.save(tmp_path / "copy.npz")
    assert policy_sha256(NumpyPolicy.load(tmp_path / "copy.npz")) == sw["policy_sha256"]
    policy.layers[0][1][0] += 1.0
    assert policy_sha256(policy) != sw["policy_sha256"]


def test_both_obstacle_kinds_become_their_messages():
    from ikq_sim.env.scenario import Box, Capsule
    from ikq_sim.remote import obstacle_message

    forearm = Capsule(id="forearm", a_m=(-0.3, 0.2, 1.0), b_m=(-0.1, 0.2, 1.05), radius_m=0.04)
    m = obstacle_message(forearm.wire(forearm.center_m))
    assert (m.kind, list(m.a_m), list(m.b_m), m.radius_m) == (
        "capsule",
        [-0.3, 0.2, 1.0],
        [-0.1, 0.2, 1.05],
        0.04,
    )
    assert not m.center_m and not m.half_extents_m and not m.quat_wxyz
    block = Box(id="red", center_m=(0.0, 0.0, 0.9), half_extents_m=(0.05, 0.06, 0.1))
    m = obstacle_message(block.wire(block.center_m))
    assert m.kind in ("", "box") and list(m.half_extents_m) == [0.05, 0.06, 0.1]
    assert not m.a_m and not m.b_m and m.radius_m == 0.0


def test_an_episode_result_goes_on_the_wire_field_by_field():
    """Every field of the message comes from the result's field of that name: one added to both
    is sent without a line in the worker; a NaN optional stays absent, lists are lists."""
    import dataclasses
    import math

    from ikq_sim.episode import EpisodeResult
    from ikq_sim.proto import jobs_pb2
    from ikq_sim.worker import RESULT_NAMES, episode_message

    names = {f.name for f in dataclasses.fields(EpisodeResult)}
    for f in jobs_pb2.EpisodeResult.DESCRIPTOR.fields:
        assert RESULT_NAMES.get(f.name, f.name) in names, f.name
    r = EpisodeResult(
        episode=3,
        seed=11,
        collided=True,
        first_contact="a|b",
        first_contact_kind="obstacle",
        first_contact_time_s=0.5,
        success=False,
        min_distance_m=-0.001,
        min_distance_pair="a|b",
        steps=40,
        sim_s=2.0,
        wall_s=1.0,
        corrector_calls=20,
        detour_steps=5,
        first_contact_arm_speed_rad_s=0.3,
        latencies_ms=[1.5, 2.5],
        detour_decision_ms=[4.0],
    )
    m = episode_message(r)
    assert (m.episode, m.seed, m.collided, m.first_contact, m.steps) == (3, 11, True, "a|b", 40)
    assert (m.min_distance_m, m.corrector_calls, m.detour_steps) == (-0.001, 20, 5)
    assert list(m.corrector_latency_ms) == [1.5, 2.5] and list(m.detour_decision_ms) == [4.0]
    assert math.isclose(m.first_contact_arm_speed_rad_s, 0.3)
    assert not m.HasField("time_to_goal_s")  # NaN in the result: never reached the goal
    assert jobs_pb2.EpisodeResult.FromString(m.SerializeToString()) == m


def test_every_mode_of_the_schema_has_its_name_and_no_other_value_is_one():
    """`ikq_sim.modes.Mode` is the schema's `Mode` by name (MODE_IKINQP_RL is "ikinqp-rl"), both
    ways; the unspecified value and values the schema lacks are refused naming the field."""
    from ikq_sim.modes import Mode
    from ikq_sim.proto import jobs_pb2

    numbers = [v.number for v in jobs_pb2.Mode.DESCRIPTOR.values if v.number]
    assert sorted(Mode.from_proto(n).to_proto() for n in numbers) == sorted(numbers)
    assert {Mode.from_proto(n) for n in numbers} == set(Mode)
    assert Mode.from_proto(jobs_pb2.MODE_IKINQP_RL) == "ikinqp-rl"
    for bad in (jobs_pb2.MODE_UNSPECIFIED, 99, -1):
        with pytest.raises(ValueError, match="invalid mode"):
            Mode.from_proto(bad)


def test_the_python_obstacle_forms_are_the_schemas():
    """The obstacle's fields are scene.proto's: the module's per-kind fields together are the
    message's, and the worker's conversion refuses a key the message lacks, naming it."""
    import ikinqp
    import pytest

    from ikq_sim.proto import scene_pb2
    from ikq_sim.remote import obstacle_message

    fields = set(scene_pb2.Obstacle.DESCRIPTOR.fields_by_name)
    assert set().union(*ikinqp._FIELDS.values()) == fields
    with pytest.raises(ValueError, match="'red': colour: not a field of ikq.v1.Obstacle"):
        obstacle_message({"id": "red", "center_m": [0, 0, 1], "colour": "red"})


def test_a_request_is_the_same_question_as_json_and_as_a_message():
    """`Request`, the loop's one typed question: its JSON form (the in-process corrector) and
    its message (over Zenoh) carry the same joint vectors, the last safe configuration only
    where there is one, and a value that is no number is refused naming the field."""
    import json

    import numpy as np
    import pytest

    from ikq_sim.correction import Request
    from ikq_sim.proto import params_pb2

    q = np.linspace(-0.3, 0.3, 7)
    box = {"id": "red", "center_m": [0.0, 0.0, 0.9], "half_extents_m": [0.05, 0.06, 0.1]}
    r = Request(q, np.zeros(7), q + 0.05, obstacles=[box], robot="panda")
    body = json.loads(r.json({"buffer_m": 0.015}))
    m = r.message("w", 3, params_pb2.CorrectorParams())
    for name in ("q0_rad", "qd0_rad_s", "q1_rad"):
        assert body[name] == list(getattr(m, name)) == [float(v) for v in getattr(r, name)]
    assert "q_last_safe_rad" not in body and not m.q_last_safe_rad
    assert body["scene"]["obstacles"] == [box] and body["params"] == {"buffer_m": 0.015}
    assert (m.world, m.scene_version, m.robot) == ("w", 3, "panda")
    safe = Request(q, q, q, q_last_safe_rad=q)
    assert json.loads(safe.json({}))["q_last_safe_rad"] == list(
        safe.message("w", 1, None).q_last_safe_rad
    )
    with pytest.raises(ValueError, match="invalid q1_rad"):
        Request(q, q, ["x"] * 7).json({})


def test_a_worker_keeps_only_the_last_scenarios_env():
    """Memory flat over a run of many scenarios (issue 35): the env of the job's scenario is
    kept for the next job of the same one, and dropped when another scenario comes."""
    from importlib import resources
    from types import SimpleNamespace

    from ikq_sim.proto import jobs_pb2
    from ikq_sim.worker import Worker

    def spec(name: str) -> jobs_pb2.JobSpec:
        text = (resources.files("ikq_sim") / "scenarios" / f"{name}.toml").read_text()
        return jobs_pb2.JobSpec(job_id=f"{name}--e0", scenario_toml=text)

    w = SimpleNamespace(_envs={})
    first = Worker.env_for(w, spec("middle"))
    assert Worker.env_for(w, spec("middle")) is first
    other = Worker.env_for(w, spec("far-away"))
    assert other is not first and list(w._envs.values()) == [other]
