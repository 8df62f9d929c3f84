"""The rerun bridge turns trace samples and episode events into the documented entities; read
back with rerun's own reader. Runs in .venv-viz (scripts/test.sh), where rerun-sdk lives."""

from __future__ import annotations

import argparse
import math

import numpy as np

from ikq_sim import task_model
from ikq_sim.proto import correction_pb2, jobs_pb2, scene_pb2, trace_pb2
from ikq_sim.rerun_bridge import Bridge, RobotView, Viewers, rrd_contents, rrd_path

RUN, JOB = "unit-run", "middle--ikinqp-rl--n7--e0"


def viewers(save):
    args = argparse.Namespace(spawn=False, serve=False, rerun_connect=[], save=save, viewer_port=0)
    v = Viewers(args)
    v.start()
    return v


def start_event(robot: str = "") -> bytes:
    box = scene_pb2.Obstacle(id="red", center_m=[0.0, 0.0, 0.9], half_extents_m=[0.04, 0.04, 0.06])
    forearm = scene_pb2.Obstacle(
        id="forearm", kind="capsule", a_m=[-0.3, 0.2, 1.0], b_m=[-0.1, 0.2, 1.0], radius_m=0.04
    )
    ev = trace_pb2.EpisodeEvent(run=RUN, job_id=JOB)
    ev.start.CopyFrom(
        trace_pb2.EpisodeStart(
            scenario="middle",
            mode=jobs_pb2.MODE_IKINQP_RL,
            n_points=7,
            obstacles=[
                trace_pb2.EpisodeObstacle(obstacle=box, appear_at_step=5),
                trace_pb2.EpisodeObstacle(obstacle=forearm, appear_at_step=5),
            ],
            target=scene_pb2.Obstacle(
                id="target", center_m=[-0.2, 0.2, 0.83], half_extents_m=[0.03, 0.03, 0.025]
            ),
            goal_m=[-0.2, 0.2, 0.87],
            buffer_m=0.015,
            control_dt_s=0.05,
            robot=robot,
        )
    )
    return ev.SerializeToString()


def sample(step: int, hold: bool, arm: task_model.Arm = task_model.KINOVA3) -> bytes:
    q = np.asarray(arm.initial_q_rad) + 0.01 * step
    return trace_pb2.TraceSample(
        run=RUN,
        job_id=JOB,
        step=step,
        t_s=0.05 * step,
        distance_m=0.1 - 0.001 * step,
        q_rad=q.tolist(),
        proposed_q_rad=(q + 0.05).tolist(),
        executed_q_rad=q.tolist(),
        source=trace_pb2.ACTION_SOURCE_HOLD if hold else trace_pb2.ACTION_SOURCE_CORRECTED,
        status=correction_pb2.CORRECTION_STATUS_OK,
        latency_ms=1.5,
        certificate_m=math.nan if hold else 0.05,
    ).SerializeToString()


def test_an_episode_becomes_series_shapes_and_an_outcome(tmp_path):
    v = viewers(tmp_path / "run.rrd")
    bridge = Bridge(RobotView.load("kinova3"), v.recording)
    bridge.handle("event", start_event())
    for step in range(1, 13):
        bridge.handle("trace", sample(step, hold=step == 8))
    end = trace_pb2.EpisodeEvent(run=RUN, job_id=JOB)
    end.end.CopyFrom(
        jobs_pb2.EpisodeResult(
            steps=12, success=True, min_distance_m=0.088, min_distance_pair="peg|table"
        )
    )
    bridge.handle("event", end.SerializeToString())
    v.close(bridge.recordings.values())

    got = rrd_contents(tmp_path / "run.rrd")
    rows, texts = got["rows"], got["texts"]
    assert got["recordings"] == [RUN]
    e = f"/episodes/{JOB}"
    for series in ("distance/measured_m", "distance/buffer_m", "status/code", "world/arm"):
        assert rows[f"{e}/{series}"] == 12, series
    assert rows[f"{e}/corrector/latency_ms"] == 12
    assert rows[f"{e}/distance/certificate_m"] == 11  # not at the held step
    assert rows[f"{e}/status/events"] == 1  # the hold
    # the robot's meshes: each link's mesh once, its pose at every step
    assert len(task_model.KINOVA3.links) == 9
    for link in task_model.KINOVA3.links:
        assert rows[f"{e}/world/robot/{link}#static"] == 1, link
        assert rows[f"{e}/world/robot/{link}"] == 12, link
    assert rows[f"{e}/world/obstacles"] == 1  # once, when they appear at step 5
    assert rows[f"{e}/world/capsule_obstacles"] == 1
    assert rows[f"{e}/world/fixed#static"] == 1 and rows[f"{e}/world/target#static"] == 1
    (outcome,) = texts[f"{e}/outcome"]
    assert "collided: no" in outcome and "success: yes" in outcome and "0.0880 m" in outcome
    assert bridge.rejected == 0


def test_an_episode_is_drawn_with_the_robot_its_start_names(tmp_path):
    v = viewers(tmp_path / "panda.rrd")
    bridge = Bridge(RobotView.load("kinova3"), v.recording)
    bridge.handle("event", start_event("panda"))
    for step in range(1, 4):
        bridge.handle("trace", sample(step, hold=False, arm=task_model.PANDA))
    bridge.handle("event", start_event("baxter"))  # no such model: dropped, counted
    bridge.handle("event", start_event("../" * 5000 + "etc"))  # never a path, never echoed whole
    v.close(bridge.recordings.values())
    rows = rrd_contents(tmp_path / "panda.rrd")["rows"]
    e = f"/episodes/{JOB}"
    for link in task_model.PANDA.links:
        assert rows[f"{e}/world/robot/{link}#static"] == 1, link
        assert rows[f"{e}/world/robot/{link}"] == 3, link
    assert f"{e}/world/robot/shoulder#static" not in rows  # no Kinova link
    assert bridge.rejected == 2


def test_malformed_messages_are_counted_and_dropped(tmp_path):
    v = viewers(tmp_path / "bad.rrd")
    bridge = Bridge(RobotView.load("kinova3", meshes=False), v.recording)
    bridge.handle("trace", b"\xff\x00garbage")
    short = trace_pb2.TraceSample(run=RUN, job_id=JOB, step=1, q_rad=[0.1, 0.2])
    bridge.handle("trace", short.SerializeToString())
    bad_name = trace_pb2.TraceSample(run="a/b", job_id=JOB, step=1, q_rad=[0.0] * 7)
    bridge.handle("trace", bad_name.SerializeToString())
    assert bridge.rejected == 3
    v.close(bridge.recordings.values())


def test_later_runs_are_saved_beside_the_first(tmp_path):
    first = tmp_path / "run.rrd"
    assert rrd_path(first, "a", first=True) == first
    assert rrd_path(first, "b", first=False) == tmp_path / "run-b.rrd"


def test_the_shields_brake_shows_as_a_hold_and_a_policy_step_as_the_policys():
    from ikq_sim import rerun_bridge as rb

    brake = trace_pb2.TraceSample(source=trace_pb2.ACTION_SOURCE_SHIELD)
    assert rb.status_code(brake) == rb.STATUS_HOLD
    assert rb.status_code(trace_pb2.TraceSample(source=trace_pb2.ACTION_SOURCE_POLICY)) == (
        rb.STATUS_POLICY
    )


def moving_sample(step: int, planned: bool) -> bytes:
    """A corrected step in a scene where the forearm moves: the scene it saw, and (unless
    `planned` is False) the forearm as the corrector planned the step against it."""
    msg = trace_pb2.TraceSample.FromString(sample(step, hold=False))
    y = 0.3 - 0.02 * step
    msg.obstacles.append(
        scene_pb2.Obstacle(
            id="forearm",
            kind="capsule",
            a_m=[-0.3, y, 1.0],
            b_m=[-0.1, y, 1.0],
            radius_m=0.04,
            a_velocity_m_s=[0.0, -0.4, 0.0],
            b_velocity_m_s=[0.0, -0.4, 0.0],
        )
    )
    msg.obstacles.append(
        scene_pb2.Obstacle(id="red", center_m=[0.0, 0.0, 0.9], half_extents_m=[0.04, 0.04, 0.06])
    )
    if planned:
        msg.planned_against.append(
            scene_pb2.Obstacle(
                id="forearm",
                kind="capsule",
                a_m=[-0.3, y - 0.01, 1.0],
                b_m=[-0.1, y - 0.01, 1.0],
                radius_m=0.05,
            )
        )
    return msg.SerializeToString()


def test_moving_obstacles_follow_the_samples_with_the_volume_planned_against(tmp_path):
    v = viewers(tmp_path / "moving.rrd")
    bridge = Bridge(RobotView.load("kinova3", meshes=False), v.recording)
    bridge.handle("event", start_event())
    for step in range(1, 7):
        bridge.handle("trace", moving_sample(step, planned=step != 4))
    v.close(bridge.recordings.values())
    rows = rrd_contents(tmp_path / "moving.rrd")["rows"]
    e = f"/episodes/{JOB}"
    # the scene is drawn where each step saw it, not once from the start
    assert rows[f"{e}/world/capsule_obstacles"] == 6
    assert rows[f"{e}/world/obstacles"] == 6
    # the swept forearm at the 5 planned steps, cleared at the one without
    assert rows[f"{e}/world/planned_against/capsules"] >= 5
    assert bridge.rejected == 0


def test_a_sample_with_an_undrawable_obstacle_is_dropped():
    bridge = Bridge(RobotView.load("kinova3", meshes=False), lambda run: _NullRecording())
    bridge.handle("event", start_event())
    for bad in (
        {"a_m": [0.0, 0.0]},
        {"radius_m": -0.1},
        {"radius_m": math.nan},
    ):
        msg = trace_pb2.TraceSample.FromString(moving_sample(1, planned=True))
        o = msg.obstacles[0]
        for k, val in bad.items():
            if isinstance(val, list):
                del getattr(o, k)[:]
                getattr(o, k).extend(val)
            else:
                setattr(o, k, val)
        bridge.handle("trace", msg.SerializeToString())
    msg = trace_pb2.TraceSample.FromString(moving_sample(1, planned=True))
    for _ in range(300):
        msg.planned_against.append(msg.planned_against[0])
    bridge.handle("trace", msg.SerializeToString())
    assert bridge.rejected == 4


class _NullRecording:
    """A recording that keeps nothing (the test only counts what the bridge refuses)."""

    def log(self, *args, **kwargs) -> None:
        pass

    def send_blueprint(self, *args, **kwargs) -> None:
        pass

    def set_time(self, *args, **kwargs) -> None:
        pass
