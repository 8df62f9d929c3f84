"""`ikq-rerun`: watch an evaluation in rerun. Subscribes to the workers' trace samples and
episode events on Zenoh (every run, one run, or one episode) and streams them to rerun: a
viewer it spawns (default), a running viewer (--rerun-connect), the web viewer it serves
(--serve), and/or an .rrd file (--save, headless). One rerun recording per run (its recording
id is the run name); every episode under its own entity path:

    episodes/<job_id>/distance/measured_m      MuJoCo's clearance after each step (the honest one)
    episodes/<job_id>/distance/buffer_m        the collision buffer, as a reference line
    episodes/<job_id>/distance/certificate_m   the corrector's exact distance at the executed point
    episodes/<job_id>/corrector/latency_ms     round trip of the correction behind the step
    episodes/<job_id>/status/code              0 policy (baseline), 1 ok, 2 truncated, 3 failsafe,
                                               4 hold (no usable correction), 5 evading
    episodes/<job_id>/status/events            text: every truncated, failsafe, held or evading step
    episodes/<job_id>/world/robot/<link>       the robot's visual meshes at the measured q
    episodes/<job_id>/world/arm                the corrector's collision capsules at the measured q
                                               (hidden in the layout: tick it to see them)
    episodes/<job_id>/world/fixed              table and pedestal boxes
    episodes/<job_id>/world/target, /goal      the yellow block and the point the peg is sent to
    episodes/<job_id>/world/obstacles          red boxes, from the step each appears (and capsules,
                  .../world/capsule_obstacles  `capsule_obstacles`); where something moves, at each
                                               step where that step's decision saw them
    episodes/<job_id>/world/planned_against    corrected, something moving: each moving obstacle as
                                               the corrector planned the executed step against it
    episodes/<job_id>/world/proposed           peg tip at the policy's proposed target
    episodes/<job_id>/world/executed           peg tip at the set-point the simulator was given
    episodes/<job_id>/world/peg_path           the peg tip's path so far
    episodes/<job_id>/outcome                  text at the last step: collided, success, closest

Timelines: `step` (control steps) and `sim_time` (simulated seconds). Workers do not depend on
rerun; this bridge does, and runs from its own venv (`.venv-viz/bin/ikq-rerun`, made by
scripts/setup.sh: rerun-sdk needs numpy >= 2, robosuite numpy < 2). Stop it with Ctrl-C or
SIGTERM: it keeps receiving for --drain-s, then flushes and exits.

    ikq-rerun                                   # spawn a viewer, show every run
    ikq-rerun --run table1-20261214 --save run.rrd
    ikq-rerun --serve --web-port 9090 --bind 0.0.0.0
"""

from __future__ import annotations

import argparse
import logging
import math
import queue
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from google.protobuf.message import DecodeError

from ikq_sim import arms, keys, task_model
from ikq_sim.modes import Mode
from ikq_sim.net import add_zenoh_args, instance_id, open_session
from ikq_sim.proto import correction_pb2, jobs_pb2, trace_pb2
from ikq_sim.provenance import add_version_flag
from ikq_sim.robot_geometry import (
    RobotGeometry,
    fixed_environment,
    load_visual_meshes,
    quat_z_onto_wxyz,
)

try:
    import rerun as rr
    import rerun.blueprint as rrb
except ImportError:  # the workers' venv: main() says where the bridge runs
    rr = rrb = None

log = logging.getLogger("ikq-rerun")

APP_ID = "ikq-rerun"
DEFAULT_CONNECT = "rerun+http://127.0.0.1:9876/proxy"
STATUS_POLICY, STATUS_OK, STATUS_TRUNCATED, STATUS_FAILSAFE, STATUS_HOLD, STATUS_EVADING = range(6)
STATUS_NAMES = ("policy", "ok", "truncated", "failsafe", "hold", "evading")
RED, YELLOW, GREY, BLUE, ORANGE, GREEN = (
    (220, 40, 40),
    (235, 200, 40),
    (150, 150, 150),
    (70, 130, 220),
    (245, 150, 40),
    (40, 170, 80),
)
PLANNED = (220, 40, 40, 50)  # where a moving obstacle can be during the step: translucent red
MAX_SAMPLE_OBSTACLES = 256  # the corrector's own bound on a scene (ikinqp::scene::MAX_OBSTACLES)


def status_code(sample: trace_pb2.TraceSample) -> int:
    # a hold, or the shield's brake in place of the policy's action
    if sample.source in (trace_pb2.ACTION_SOURCE_HOLD, trace_pb2.ACTION_SOURCE_SHIELD):
        return STATUS_HOLD
    if sample.source == trace_pb2.ACTION_SOURCE_POLICY:
        return STATUS_POLICY
    return {
        correction_pb2.CORRECTION_STATUS_TRUNCATED: STATUS_TRUNCATED,
        correction_pb2.CORRECTION_STATUS_FAILSAFE: STATUS_FAILSAFE,
        correction_pb2.CORRECTION_STATUS_EVADING: STATUS_EVADING,
    }.get(sample.status, STATUS_OK)


def outcome_text(job_id: str, r: jobs_pb2.EpisodeResult) -> str:
    lines = [
        f"# {job_id}",
        f"- collided: {'yes' if r.collided else 'no'}"
        + (f" ({r.first_contact}, {r.first_contact_time_s:.2f} s)" if r.collided else ""),
        f"- success: {'yes' if r.success else 'no'}",
        f"- closest distance: {r.min_distance_m:.4f} m ({r.min_distance_pair})",
        f"- steps: {r.steps} ({r.sim_s:.2f} s simulated, {r.wall_s:.2f} s wall)",
    ]
    if r.corrector_calls:
        lines.append(
            f"- corrections: {r.corrector_calls} (truncated {r.truncated}, failsafe "
            f"{r.failsafe}, held {r.held}), waiting {r.corrector_wait_s:.2f} s"
        )
    if r.stalled_steps or r.detours_started:
        lines.append(
            f"- detours: {r.detours_started} started, {r.detours_completed} followed to the end "
            f"({r.stalled_steps} stall detections)"
        )
    return "\n".join(lines)


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals, for shading (rerun draws a mesh without them flat)."""
    v = vertices.astype(np.float64)
    a, b, c = (v[triangles[:, k]] for k in range(3))
    n = np.cross(b - a, c - a)
    out = np.zeros_like(v)
    for k in range(3):
        np.add.at(out, triangles[:, k], n)
    length = np.linalg.norm(out, axis=1, keepdims=True)
    return (out / np.where(length > 0, length, 1.0)).astype(np.float32)


def mesh_archetypes(meshes: dict[str, dict]) -> dict:
    """One rerun Mesh3D per link from `load_visual_meshes`."""
    return {
        link: rr.Mesh3D(
            vertex_positions=m["vertices_m"],
            triangle_indices=m["triangles"],
            vertex_normals=vertex_normals(m["vertices_m"], m["triangles"]),
            vertex_colors=m["colors"],
        )
        for link, m in meshes.items()
    }


def box_arrays(boxes) -> dict:
    """rerun Boxes3D fields for `ikq.v1.Obstacle`-shaped boxes (messages or dicts)."""

    def get(b, name):
        return list(b[name]) if isinstance(b, dict) else list(getattr(b, name))

    quats = []
    for b in boxes:
        q = get(b, "quat_wxyz") or [1.0, 0.0, 0.0, 0.0]
        quats.append([q[1], q[2], q[3], q[0]])
    return {
        "centers": [get(b, "center_m") for b in boxes],
        "half_sizes": [get(b, "half_extents_m") for b in boxes],
        "quaternions": quats,
    }


def checked_obstacles(obstacles, name: str) -> list:
    """A sample's obstacles, each a drawable box or capsule (3-vectors, a unit-length-ish
    quaternion or none, finite positive sizes); a ValueError naming the field otherwise."""
    if len(obstacles) > MAX_SAMPLE_OBSTACLES:
        raise ValueError(f"{name}: {len(obstacles)} obstacles, at most {MAX_SAMPLE_OBSTACLES}")
    for i, o in enumerate(obstacles):
        if o.kind == "capsule":
            fields = {"a_m": 3, "b_m": 3}
            sizes = [o.radius_m]
        else:
            fields = {"center_m": 3, "half_extents_m": 3}
            sizes = list(o.half_extents_m)
            if len(o.quat_wxyz) not in (0, 4):
                raise ValueError(f"{name}[{i}].quat_wxyz: {len(o.quat_wxyz)} values, expected 4")
        for f, n in fields.items():
            v = getattr(o, f)
            if len(v) != n or not all(math.isfinite(x) for x in v):
                raise ValueError(f"{name}[{i}].{f}: expected {n} finite values")
        if not all(math.isfinite(x) and x > 0 for x in sizes):
            raise ValueError(f"{name}[{i}]: sizes must be finite and positive")
    return list(obstacles)


def capsule_arrays(capsules) -> dict:
    """rerun Capsules3D fields for capsule `ikq.v1.Obstacle`s: each starts at a and runs along
    its rotated z to b."""
    quats = [quat_z_onto_wxyz(c.a_m, c.b_m) for c in capsules]
    return {
        "translations": [list(c.a_m) for c in capsules],
        "quaternions": [[q[1], q[2], q[3], q[0]] for q in quats],
        "lengths": [math.dist(c.a_m, c.b_m) for c in capsules],
        "radii": [c.radius_m for c in capsules],
    }


@dataclass
class RobotView:
    """How the bridge draws one robot: its corrector model, the table and mount around it, and
    its visual meshes as rerun archetypes (None: capsules only)."""

    geometry: RobotGeometry
    fixed_boxes: list[dict]
    meshes: dict | None = None

    @staticmethod
    def load(robot: str, meshes: bool = True, urdf: Path | None = None) -> RobotView:
        """The shipped model of `robot` (its URDF replaced by `urdf` when given)."""
        return RobotView(
            RobotGeometry.load(urdf, robot=robot),
            fixed_environment(robot=robot),
            mesh_archetypes(load_visual_meshes(robot=robot)) if meshes else None,
        )


@dataclass
class EpisodeView:
    """What the bridge remembers of one episode."""

    path: str
    robot: RobotView
    start: trace_pb2.EpisodeStart | None = None
    samples: int = 0
    last_step: int = 0
    shown_obstacles: tuple[str, ...] = ()
    planned_shown: bool = False
    peg_path: list = field(default_factory=list)
    ended: bool = False


class Bridge:
    """Turns decoded messages into rerun logs. `make_recording(run)` returns the rerun
    `RecordingStream` for a run, with its sinks set. Each episode is drawn with the robot its
    start names (`robot_view(name)`, loaded once per robot; `default` for an episode whose start
    names none or has not arrived)."""

    def __init__(self, default: RobotView, make_recording, follow=True, robot_view=None):
        self.default = default
        self.views: dict[str, RobotView] = {}
        self.robot_view = robot_view or (
            lambda name: RobotView.load(name, meshes=default.meshes is not None)
        )
        self.follow = follow  # lay the views out for every new episode, not just the first
        self.make_recording = make_recording
        self.recordings: dict[str, object] = {}
        self.episodes: dict[tuple[str, str], EpisodeView] = {}
        self.laid_out: set[str] = set()  # runs whose recording got its blueprint
        self.rejected = 0

    def recording(self, run: str):
        rec = self.recordings.get(run)
        if rec is None:
            rec = self.recordings[run] = self.make_recording(run)
            log.info("recording run %s", run)
        return rec

    def episode(self, run: str, job_id: str) -> EpisodeView:
        key = (run, job_id)
        ep = self.episodes.get(key)
        if ep is None:
            keys.check_chunk("run", run)
            keys.check_chunk("job id", job_id)
            ep = self.episodes[key] = EpisodeView(path=f"episodes/{job_id}", robot=self.default)
        return ep

    def view(self, robot: str) -> RobotView:
        """How to draw `robot` (the default for an empty name); ValueError for one that is not
        a shipped arm (its name is never a path, and is shown cut to 40 characters)."""
        if not robot:
            return self.default
        if robot not in arms.arm_names():
            shown = robot if len(robot) <= 40 else robot[:40] + "..."
            raise ValueError(f"robot {shown!r}: not a shipped arm {arms.arm_names()}")
        if robot not in self.views:
            try:
                self.views[robot] = self.robot_view(robot)
            except (OSError, KeyError) as e:
                raise ValueError(f"robot {robot!r}: cannot load its model: {e}") from e
        return self.views[robot]

    def handle(self, kind: str, payload: bytes) -> None:
        """One message from Zenoh; bad ones are counted and logged, never raised."""
        try:
            if kind == "trace":
                self.on_sample(trace_pb2.TraceSample.FromString(payload))
            else:
                self.on_event(trace_pb2.EpisodeEvent.FromString(payload))
        except (DecodeError, ValueError) as e:
            self.rejected += 1
            log.warning("ignored a malformed %s message: %s", kind, e)

    def on_event(self, ev: trace_pb2.EpisodeEvent) -> None:
        ep = self.episode(ev.run, ev.job_id)
        rec = self.recording(ev.run)
        which = ev.WhichOneof("event")
        if which == "start":
            ep.robot = self.view(ev.start.robot)
            if self.follow or ev.run not in self.laid_out:
                rec.send_blueprint(blueprint(ep.path, meshes=ep.robot.meshes is not None))
                self.laid_out.add(ev.run)
            ep.start = ev.start
            s = ev.start
            rec.log(
                f"{ep.path}/world/fixed",
                rr.Boxes3D(**box_arrays(ep.robot.fixed_boxes), colors=GREY, fill_mode="solid"),
                static=True,
            )
            rec.log(
                f"{ep.path}/world/target",
                rr.Boxes3D(**box_arrays([s.target]), colors=YELLOW, fill_mode="solid"),
                static=True,
            )
            rec.log(
                f"{ep.path}/world/goal", rr.Points3D([list(s.goal_m)], radii=0.008), static=True
            )
            for link, mesh in (ep.robot.meshes or {}).items():
                rec.log(f"{ep.path}/world/robot/{link}", mesh, static=True)
            mode = Mode.from_proto(s.mode)
            if mode == Mode.CORRECTED:
                mode = f"{mode} n={s.n_points}"
            rec.log(
                f"{ep.path}/distance/buffer_m",
                rr.SeriesLines(colors=RED, names="buffer", widths=1.0),
                static=True,
            )
            rec.log(
                f"{ep.path}/distance/measured_m",
                rr.SeriesLines(colors=BLUE, names=f"MuJoCo clearance ({mode})"),
                static=True,
            )
            rec.log(
                f"{ep.path}/distance/certificate_m",
                rr.SeriesLines(colors=GREEN, names="corrector certificate"),
                static=True,
            )
        elif which == "end":
            ep.ended = True
            rec.set_time("step", sequence=ep.last_step)
            rec.log(f"{ep.path}/outcome", rr.TextDocument(outcome_text(ev.job_id, ev.end)))

    def on_sample(self, s: trace_pb2.TraceSample) -> None:
        ep = self.episode(s.run, s.job_id)
        rec = self.recording(s.run)
        geometry, meshes = ep.robot.geometry, ep.robot.meshes
        if len(s.q_rad) != len(geometry.arm_joints):
            raise ValueError(
                f"q_rad has {len(s.q_rad)} values, expected {len(geometry.arm_joints)}"
            )
        ep.samples += 1
        ep.last_step = max(ep.last_step, s.step)
        rec.set_time("step", sequence=s.step)
        rec.set_time("sim_time", duration=s.t_s)
        p = ep.path
        if math.isfinite(s.distance_m):
            rec.log(f"{p}/distance/measured_m", rr.Scalars(s.distance_m))
        if ep.start is not None:
            rec.log(f"{p}/distance/buffer_m", rr.Scalars(ep.start.buffer_m))
            if s.obstacles:  # something moves: draw the scene the step's decision saw
                self.log_obstacles(rec, ep, checked_obstacles(s.obstacles, "obstacles"))
                ep.shown_obstacles = ()
            else:
                self.show_obstacles(rec, ep, s.step)
            self.show_planned(rec, ep, checked_obstacles(s.planned_against, "planned_against"))
        if math.isfinite(s.certificate_m) and s.source == trace_pb2.ACTION_SOURCE_CORRECTED:
            rec.log(f"{p}/distance/certificate_m", rr.Scalars(s.certificate_m))
            rec.log(f"{p}/status/detour", rr.Scalars(float(s.from_detour)))
        code = status_code(s)
        rec.log(f"{p}/status/code", rr.Scalars(code))
        if s.source != trace_pb2.ACTION_SOURCE_POLICY:
            rec.log(f"{p}/corrector/latency_ms", rr.Scalars(s.latency_ms))
        if code in (STATUS_TRUNCATED, STATUS_FAILSAFE, STATUS_HOLD, STATUS_EVADING):
            rec.log(
                f"{p}/status/events",
                rr.TextLog(f"step {s.step}: {STATUS_NAMES[code]}", level="WARN"),
            )
        poses = geometry.link_poses(s.q_rad)
        for link in meshes or {}:
            pos, rot = poses[link]
            rec.log(f"{p}/world/robot/{link}", rr.Transform3D(translation=pos, mat3x3=rot))
        caps = geometry.world_capsules(poses=poses)
        rec.log(
            f"{p}/world/arm",
            rr.Capsules3D(
                lengths=caps.length_m,
                radii=caps.radius_m,
                translations=caps.start_m,
                quaternions=caps.quat_xyzw,
                colors=ORANGE if code == STATUS_HOLD else BLUE,
            ),
        )
        tip = geometry.peg_tip_m(poses=poses)
        ep.peg_path.append(tip)
        rec.log(f"{p}/world/peg_path", rr.LineStrips3D([np.asarray(ep.peg_path)], colors=BLUE))
        for name, q, color in (
            ("proposed", s.proposed_q_rad, RED),
            ("executed", s.executed_q_rad, GREEN),
        ):
            if len(q) == len(geometry.arm_joints):
                rec.log(
                    f"{p}/world/{name}",
                    rr.Points3D([geometry.peg_tip_m(q)], radii=0.006, colors=color),
                )

    def show_obstacles(self, rec, ep: EpisodeView, step: int) -> None:
        """The start's obstacles that have appeared by `step`, where the episode placed them."""
        present = [o.obstacle for o in ep.start.obstacles if o.appear_at_step <= step]
        ids = tuple(o.id for o in present)
        if ids != ep.shown_obstacles and present:
            self.log_obstacles(rec, ep, present)
            ep.shown_obstacles = ids

    def log_obstacles(self, rec, ep: EpisodeView, obstacles: list) -> None:
        boxes = [o for o in obstacles if o.kind != "capsule"]
        capsules = [o for o in obstacles if o.kind == "capsule"]
        rec.log(
            f"{ep.path}/world/obstacles",
            rr.Boxes3D(
                **box_arrays(boxes), colors=RED, labels=[o.id for o in boxes], fill_mode="solid"
            ),
        )
        rec.log(
            f"{ep.path}/world/capsule_obstacles",
            rr.Capsules3D(**capsule_arrays(capsules), colors=RED, labels=[o.id for o in capsules]),
        )

    def show_planned(self, rec, ep: EpisodeView, planned: list) -> None:
        """Where the corrector planned this step against each moving obstacle (translucent),
        cleared at a step that carries none."""
        path = f"{ep.path}/world/planned_against"
        if not planned:
            if ep.planned_shown:
                rec.log(path, rr.Clear(recursive=True))
                ep.planned_shown = False
            return
        boxes = [o for o in planned if o.kind != "capsule"]
        capsules = [o for o in planned if o.kind == "capsule"]
        rec.log(f"{path}/boxes", rr.Boxes3D(**box_arrays(boxes), colors=PLANNED))
        rec.log(f"{path}/capsules", rr.Capsules3D(**capsule_arrays(capsules), colors=PLANNED))
        ep.planned_shown = True


def blueprint(episode_path: str, meshes: bool = True):
    """The layout: one episode's robot and scene in 3D (its visual meshes; the corrector's
    capsules hidden, a tick away in the view's entity list), its distance to collision against
    the buffer and the corrector's certificate, the correction round trip and the corrector's
    status in views of their own, and its outcome; the time cursor follows the newest data.
    Every other episode is in the streams panel."""
    hidden = {f"{episode_path}/world/arm": rrb.EntityBehavior(visible=False)} if meshes else {}
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.TimeSeriesView(
                    origin=f"{episode_path}/distance", name="distance to collision (m)"
                ),
                rrb.TimeSeriesView(
                    origin=f"{episode_path}/corrector", name="correction round trip (ms)"
                ),
                rrb.TimeSeriesView(
                    origin=f"{episode_path}/status",
                    name="status: 0 policy, 1 ok, 2 truncated, 3 failsafe, 4 hold",
                ),
                rrb.TextDocumentView(origin=f"{episode_path}/outcome", name="outcome"),
                row_shares=[3, 2, 2, 2],
            ),
            rrb.Spatial3DView(
                origin="/",
                contents=f"{episode_path}/world/**",
                overrides=hidden,
                name="robot, scene, peg tip",
                eye_controls=rrb.EyeControls3D(
                    position=[0.9, -1.1, 1.5], look_target=[-0.15, 0.05, 0.95], eye_up=[0, 0, 1]
                ),
            ),
            column_shares=[2, 3],
        ),
        rrb.TimePanel(timeline="step", play_state="following", state="collapsed"),
        collapse_panels=True,
    )


def rrd_contents(path: str | Path) -> dict:
    """What an .rrd file holds, read with rerun's own reader: its recording ids, rows per entity
    on the timelines (static rows, such as styles and fixed boxes, under "<path>#static"), each
    entity's timelines, and the text of every TextDocument."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    out = {
        "recordings": [e.recording_id for e in reader.recordings() if e.kind == "recording"],
        "rows": {},
        "texts": {},
        "timelines": {},
    }
    for chunk in reader.store().stream():
        entity = str(chunk.entity_path)
        key = f"{entity}#static" if chunk.is_static else entity
        out["rows"][key] = out["rows"].get(key, 0) + chunk.num_rows
        seen = set(out["timelines"].get(entity, [])) | set(chunk.timeline_names)
        out["timelines"][entity] = sorted(seen)
        batch = chunk.to_record_batch()
        if "TextDocument:text" in batch.schema.names:
            texts = batch.column(batch.schema.names.index("TextDocument:text")).to_pylist()
            out["texts"].setdefault(entity, []).extend(t[0] for t in texts if t)
    return out


def rrd_path(save: Path, run: str, first: bool) -> Path:
    """The first run goes to `save`; any later one beside it, named after the run."""
    return save if first else save.with_name(f"{save.stem}-{run}{save.suffix or '.rrd'}")


class Viewers:
    """The rerun sinks the flags ask for, shared by every run's recording."""

    def __init__(self, args):
        self.args = args
        self.urls: list[str] = []
        self.children: list[subprocess.Popen] = []
        self.saved: list[Path] = []

    def start(self) -> None:
        a = self.args
        if a.spawn:
            rr.spawn(port=a.viewer_port, connect=False)
            self.urls.append(f"rerun+http://127.0.0.1:{a.viewer_port}/proxy")
        if a.serve:
            exe = Path(sys.executable).with_name("rerun")
            cmd = [
                str(exe if exe.is_file() else "rerun"),
                "--serve-web",
                "--port",
                str(a.grpc_port),
                "--web-viewer-port",
                str(a.web_port),
                "--bind",
                a.bind,
            ]
            self.children.append(subprocess.Popen(cmd, stdin=subprocess.DEVNULL))
            self.urls.append(f"rerun+http://127.0.0.1:{a.grpc_port}/proxy")
            host = "localhost" if a.bind in ("0.0.0.0", "::", "127.0.0.1") else a.bind
            print(
                f"ikq-rerun: web viewer at http://{host}:{a.web_port}/"
                f"?url=rerun%2Bhttp://{host}:{a.grpc_port}/proxy",
                file=sys.stderr,
            )
        self.urls.extend(a.rerun_connect)

    def recording(self, run: str):
        rec = rr.RecordingStream(APP_ID, recording_id=run)
        sinks = [rr.GrpcSink(u) for u in self.urls]
        if self.args.save:
            path = rrd_path(self.args.save, run, first=not self.saved)
            path.parent.mkdir(parents=True, exist_ok=True)
            self.saved.append(path)
            sinks.append(rr.FileSink(str(path)))
        rec.set_sinks(*sinks)
        rec.send_recording_name(run)
        return rec

    def close(self, recordings) -> None:
        for rec in recordings:
            rec.flush()
            rec.disconnect()
        for p in self.saved:
            log.info("saved %s", p)
        for c in self.children:
            c.terminate()
            try:
                c.wait(5)
            except subprocess.TimeoutExpired:
                c.kill()


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        prog="ikq-rerun", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_version_flag(p)
    p.add_argument("--run", default=None, help="show only this run (default: every run)")
    p.add_argument("--episode", default=None, help="show only this job id (needs --run)")
    v = p.add_argument_group("rerun (default, without any of these: --spawn)")
    v.add_argument("--spawn", action="store_true", help="spawn a native viewer")
    v.add_argument("--viewer-port", type=int, default=9876, help="the spawned viewer's port")
    v.add_argument(
        "--rerun-connect",
        nargs="?",
        const=DEFAULT_CONNECT,
        action="append",
        default=[],
        metavar="URL",
        help=f"stream to a running viewer or proxy (default URL {DEFAULT_CONNECT}; repeatable)",
    )
    v.add_argument("--serve", action="store_true", help="serve the web viewer (rerun --serve-web)")
    v.add_argument("--web-port", type=int, default=9090, help="the web viewer's HTTP port")
    v.add_argument("--grpc-port", type=int, default=9877, help="the served gRPC proxy's port")
    v.add_argument("--bind", default="127.0.0.1", help="address the web viewer listens on")
    v.add_argument("--save", type=Path, default=None, help="record to this .rrd file (headless)")
    p.add_argument(
        "--no-follow",
        dest="follow",
        action="store_false",
        help="keep the views on a run's first episode (default: each new episode)",
    )
    p.add_argument(
        "--urdf",
        type=Path,
        default=None,
        help="the default robot's model (default: the shipped Kinova3's; an episode that names "
        "another shipped robot is drawn with that one's)",
    )
    p.add_argument(
        "--no-meshes",
        dest="meshes",
        action="store_false",
        help="draw the robot as the corrector's capsules only, not its visual meshes "
        "(≈ 0.6 MB less per episode in a recording)",
    )
    p.add_argument(
        "--drain-s", type=float, default=1.0, help="keep receiving this long after a stop signal"
    )
    p.add_argument("--id", default=None, help="liveliness id (default: <host>-<pid>)")
    p.add_argument("--log-level", default="INFO")
    add_zenoh_args(p)
    args = p.parse_args(argv)
    try:
        if args.run:
            keys.check_chunk("run", args.run)
        if args.episode:
            if not args.run:
                p.error("--episode needs --run")
            keys.check_chunk("job id", args.episode)
    except ValueError as e:
        p.error(str(e))
    if not (args.spawn or args.serve or args.rerun_connect or args.save):
        args.spawn = True
    if not (math.isfinite(args.drain_s) and args.drain_s >= 0):
        p.error("--drain-s must be >= 0")
    if args.save and args.save.is_dir():
        p.error(f"--save {args.save} is a directory; give a file name (e.g. run.rrd)")
    args.id = args.id or instance_id()
    return args


def subscriptions(args) -> tuple[str, str]:
    if args.episode:
        return keys.trace(args.run, args.episode), keys.episode_events(args.run, args.episode)
    if args.run:
        return keys.trace_run(args.run), keys.episode_events_run(args.run)
    return keys.trace_all(), keys.episode_events_all()


def main(argv=None) -> int:
    args = parse_args(argv)
    logging.basicConfig(
        level=args.log_level.upper(),
        format="%(asctime)s %(levelname)s ikq-rerun: %(message)s",
        stream=sys.stderr,
    )
    if rr is None:
        print(
            "ikq-rerun: rerun-sdk is not installed here; run .venv-viz/bin/ikq-rerun "
            "(scripts/setup.sh makes it) or install python-sim/viz-requirements.txt",
            file=sys.stderr,
        )
        return 2
    try:
        default = RobotView.load(task_model.DEFAULT_ARM, meshes=args.meshes, urdf=args.urdf)
    except (OSError, ValueError) as e:
        print(f"ikq-rerun: cannot load the robot model: {e}", file=sys.stderr)
        return 2
    viewers = Viewers(args)
    try:
        viewers.start()
    except Exception as e:  # noqa: BLE001 - rerun raises plain exceptions (no display, ...)
        print(f"ikq-rerun: cannot start the viewer: {e}", file=sys.stderr)
        return 2
    try:
        session = open_session(args)
    except Exception as e:  # noqa: BLE001 - zenoh raises plain exceptions
        print(f"ikq-rerun: cannot open the zenoh session: {e}", file=sys.stderr)
        return 2

    inbox: queue.Queue = queue.Queue()
    trace_key, events_key = subscriptions(args)
    subs = [
        session.declare_subscriber(trace_key, lambda s: inbox.put(("trace", s.payload.to_bytes()))),
        session.declare_subscriber(
            events_key, lambda s: inbox.put(("event", s.payload.to_bytes()))
        ),
    ]
    token = session.liveliness().declare_token(keys.alive("rerun", args.id))
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    log.info("listening on %s and %s", trace_key, events_key)

    bridge = Bridge(default, viewers.recording, follow=args.follow)
    deadline = math.inf
    while time.monotonic() < deadline:
        if stop.is_set() and deadline == math.inf:
            deadline = time.monotonic() + args.drain_s
        try:
            kind, payload = inbox.get(timeout=0.1)
        except queue.Empty:
            continue
        bridge.handle(kind, payload)
    token.undeclare()
    for s in subs:
        s.undeclare()
    session.close()
    while not inbox.empty():
        bridge.handle(*inbox.get_nowait())
    viewers.close(bridge.recordings.values())
    samples = sum(e.samples for e in bridge.episodes.values())
    log.info(
        "%d runs, %d episodes, %d samples, %d malformed messages",
        len(bridge.recordings),
        len(bridge.episodes),
        samples,
        bridge.rejected,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
