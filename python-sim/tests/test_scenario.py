"""Scenario files: shipped ones load; invalid files are rejected naming the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from ikq_sim.env.scenario import SHIPPED, ScenarioError, load, parse

REPO_SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"

VALID = {
    "name": "t",
    "target": {"center_m": [0.0, 0.2, 0.825], "half_extents_m": [0.03, 0.03, 0.025]},
    "obstacles": [{"id": "red", "center_m": [0, 0, 0.9], "half_extents_m": [0.05, 0.05, 0.1]}],
}


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_load(name):
    s = load(name)
    assert s.name == name
    assert len(s.initial_q_rad) == len(s.arm.joints)
    assert s.goal_m[2] > s.target.center_m[2]
    assert name.endswith("train") == (len(s.obstacles) == 0)


def test_the_50_s_middle_is_middle_with_robosuites_horizon():
    """experiments/scenarios/middle-50s.toml (issue 38) differs from middle only in its name and
    its horizon (1000 steps, 50 s)."""
    import dataclasses

    long = load(REPO_SCENARIOS.parent / "experiments" / "scenarios" / "middle-50s.toml")
    assert (long.name, long.horizon_steps) == ("middle-50s", 1000)
    assert dataclasses.replace(long, name="middle", horizon_steps=200) == load("middle")


def test_load_by_path_with_several_boxes(tmp_path):
    p = tmp_path / "two.toml"
    p.write_text(
        'name = "two"\n[target]\ncenter_m = [0, 0.2, 0.825]\nhalf_extents_m = [0.03, 0.03, 0.025]\n'
        '[[obstacles]]\nid = "a"\ncenter_m = [0, 0, 0.9]\nhalf_extents_m = [0.05, 0.05, 0.1]\n'
        '[[obstacles]]\nid = "b"\ncenter_m = [0, -0.2, 0.9]\nhalf_extents_m = [0.02, 0.05, 0.1]\n'
        "appear_at_step = 30\n"
    )
    s = load(p)
    assert [o.id for o in s.obstacles] == ["a", "b"]
    assert s.obstacles[1].appear_at_step == 30


def _with(path, value):
    import copy

    doc = copy.deepcopy(VALID)
    node = doc
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        (("target",), KeyError, "target"),
        (("target", "half_extents_m"), [0.03, 0.0, 0.02], "target.half_extents_m[1]"),
        (("target", "center_m"), [0.0, 0.2], "target.center_m"),
        (("target", "center_m"), [0.0, float("nan"), 0.8], "target.center_m[1]"),
        (("obstacles", 0, "quat_wxyz"), [1, 1, 0, 0], "obstacles[0].quat_wxyz"),
        (("obstacles", 0, "colour"), "red", "obstacles[0]: unknown field"),
        (("obstacles", 0, "appear_at_step"), -1, "obstacles[0].appear_at_step"),
        (("obstacles", 0, "xy_jitter_m"), [0.01, 0.5], "obstacles[0].xy_jitter_m[1]"),
        (("obstacles", 0, "xy_jitter_m"), [0.01], "obstacles[0].xy_jitter_m"),
        (("target", "xy_jitter_m"), [0.01, 0.01], "target: unknown field"),
        (("name",), KeyError, "name"),
        # issue 34: what the corrector would refuse is no experiment either
        (("obstacles", 0, "center_m"), [1e9, 0.0, 0.9], "obstacles[0].center_m[0]"),
        (("obstacles", 0, "half_extents_m"), [1e9, 0.04, 0.06], "obstacles[0].half_extents_m[0]"),
        (("episode",), {"horizon_steps": 10**12}, "episode.horizon_steps"),
        (("initial",), {"q_rad": [1e300] + [0.0] * 6}, "initial.q_rad[0]"),
        (
            ("obstacles",),
            [{"center_m": [0.3, 0.3, 0.9], "half_extents_m": [0.01] * 3}] * 257,
            "obstacles: at most 256",
        ),
    ],
)
def test_invalid_fields_are_named(path, value, field):
    with pytest.raises(ScenarioError, match=field.replace("[", r"\[").replace("]", r"\]")):
        parse(_with(path, value))


def test_unknown_name_and_bad_toml(tmp_path):
    with pytest.raises(ScenarioError, match="not a shipped name"):
        load("nowhere")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [")
    with pytest.raises(ScenarioError, match="invalid TOML"):
        load(bad)


FOREARM = {
    "id": "forearm",
    "kind": "capsule",
    "a_m": [-0.3, 0.2, 1.0],
    "b_m": [-0.1, 0.2, 1.05],
    "radius_m": 0.04,
}


def _with_capsule(key, value):
    doc = _with(("obstacles",), [dict(FOREARM)])
    if value is KeyError:
        del doc["obstacles"][0][key]
    else:
        doc["obstacles"][0][key] = value
    return doc


@pytest.mark.parametrize(
    ("key", "value", "field"),
    [
        ("radius_m", -0.04, "obstacles[0].radius_m"),
        ("radius_m", 0.0, "obstacles[0].radius_m"),
        ("radius_m", True, "obstacles[0].radius_m"),
        ("radius_m", KeyError, "obstacles[0].radius_m"),
        ("b_m", [-0.3, 0.2, 1.0], "obstacles[0].b_m: must be at least"),
        ("a_m", [0.0, 0.0], "obstacles[0].a_m"),
        ("center_m", [0.0, 0.0, 1.0], "obstacles[0]: unknown field"),
        ("kind", "sphere", "obstacles[0].kind: expected 'box' or 'capsule'"),
        ("kind", ["capsule"], "obstacles[0].kind"),
    ],
)
def test_invalid_capsule_fields_are_named(key, value, field):
    with pytest.raises(ScenarioError, match=field.replace("[", r"\[").replace("]", r"\]")):
        parse(_with_capsule(key, value))


def test_a_capsule_reads_back_and_goes_to_the_corrector_where_the_episode_put_it():
    import math
    import tomllib

    from ikq_sim.env.scenario import Capsule, dumps

    s = parse(_with_capsule("xy_jitter_m", [0.02, 0.0]))
    (c,) = s.obstacles
    assert isinstance(c, Capsule) and c.kind == "capsule"
    assert parse(tomllib.loads(dumps(s))) == s
    assert c.center_m == pytest.approx((-0.2, 0.2, 1.025))
    assert c.half_length_m == pytest.approx(math.dist(c.a_m, c.b_m) / 2)
    wire = c.wire((-0.19, 0.2, 1.025))
    assert wire["kind"] == "capsule" and wire["radius_m"] == 0.04
    assert wire["a_m"] == pytest.approx([-0.29, 0.2, 1.0])
    assert wire["b_m"] == pytest.approx([-0.09, 0.2, 1.05])


@pytest.mark.parametrize("direction", [(0, 0, 1), (0, 0, -1), (1, 0, 0), (0.3, -0.5, 0.2)])
def test_the_capsule_frame_turns_z_onto_a_to_b(direction):
    import numpy as np

    from ikq_sim.robot_geometry import quat_z_onto_wxyz

    a = np.array([0.1, -0.2, 0.9])
    b = a + 0.3 * np.asarray(direction, dtype=float)
    w, x, y, z = quat_z_onto_wxyz(a, b)
    assert w * w + x * x + y * y + z * z == pytest.approx(1.0)
    # the rotation's third column (its z axis), from the quaternion
    z_axis = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
    assert a + z_axis * np.linalg.norm(b - a) == pytest.approx(b)


def test_jitter_reads_back_and_defaults_to_none():
    from ikq_sim.env.scenario import dumps

    assert parse(VALID).obstacles[0].xy_jitter_m == (0.0, 0.0)
    doc = _with(("obstacles", 0, "xy_jitter_m"), [0.02, 0.03])
    s = parse(doc)
    assert s.obstacles[0].xy_jitter_m == (0.02, 0.03)
    import tomllib

    assert parse(tomllib.loads(dumps(s))) == s


def test_the_workers_scenario_check_names_source_and_field_and_refuses_absurd_input():
    import json

    from ikq_sim.worker import check_scenarios

    good = (REPO_SCENARIOS / "far-away.toml").read_text()
    bad = good.replace("horizon_steps = 200", "horizon_steps = 200\nbogus_key = 1")
    assert check_scenarios(json.dumps([{"source": "ok.toml", "toml": good}])) == []
    (msg,) = check_scenarios(json.dumps([{"source": "mine.toml", "toml": bad}]))
    assert msg.startswith("scenario mine.toml: episode: unknown field(s) ['bogus_key']")
    assert "not JSON" in check_scenarios("not json")[0]
    assert "JSON list" in check_scenarios('{"a": 1}')[0]
    broken_toml = json.dumps([{"source": "x", "toml": "x = ["}])
    assert check_scenarios(broken_toml)[0].startswith("scenario x")
    # a start outside a joint's range, or in collision in the corrector's model, names it
    HOME = "[0.55, 0.3, 0.0, 1.8, 0.0, 1.042, -1.5707963]"  # noqa: N806 (far-away's start)
    assert HOME in good
    out_of_range = good.replace(HOME, "[0.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0]")
    (msg,) = check_scenarios(json.dumps([{"source": "far.toml", "toml": out_of_range}]))
    assert "initial.q_rad: q0_rad[1]: 3 is outside joint Actuator2 range" in msg, msg
    folded = good.replace(HOME, "[0.0, 2.2, 0.0, 0.5, 0.0, 0.5, 0.0]")
    (msg,) = check_scenarios(json.dumps([{"source": "far.toml", "toml": folded}]))
    assert "the start is in collision: forearm|table at -0.0" in msg, msg


def test_a_corrected_episode_whose_every_correction_was_refused_is_not_counted():
    """Issue 34: a scene the registry refuses held the arm for the whole episode, counted as
    0 % collisions; now such a job fails, naming the first refusal."""
    from types import SimpleNamespace

    from ikq_sim.worker import EpisodeNotRun, check_it_ran

    refused = SimpleNamespace(unanswered=200, errors=["registry: INVALID_ARGUMENT: center_m"])
    with pytest.raises(EpisodeNotRun, match="every one of its 200 corrections.*center_m"):
        check_it_ran(SimpleNamespace(corrector_calls=200), refused)
    some = SimpleNamespace(unanswered=3, errors=["a timeout"] * 3)
    check_it_ran(SimpleNamespace(corrector_calls=200), some)
    check_it_ran(SimpleNamespace(corrector_calls=0), SimpleNamespace(unanswered=0, errors=[]))
