"""`ikq-worker`: an evaluation worker. Leases episode jobs from `ikq-orchestrator`, builds the
scenario (sent as TOML in the job), keeps its world's obstacles in `ikq-registry`, runs the
episode (`baseline`: the policy alone; `ikinqp-rl`: Algorithm 1 against `ikq-corrector serve`),
publishes the episode's start and end events and a trace sample after every simulator step,
and reports the result.

In corrected mode the simulator only ever gets corrected points or holds: when the corrector
does not answer in time (or answers with an error) the arm holds and the episode counts it.
The worker exits when the orchestrator says the run is finished, or after --idle-exit-s without
an orchestrator.
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import math
import re
import sys
import threading
import time
import tomllib

import numpy as np
import zenoh

from ikq_sim import keys, task_model
from ikq_sim.modes import Mode
from ikq_sim.net import add_zenoh_args, instance_id, open_session
from ikq_sim.proto import correction_pb2, error_pb2, jobs_pb2, scene_pb2, trace_pb2
from ikq_sim.provenance import add_version_flag, software
from ikq_sim.remote import (
    Replicas,
    ServiceError,
    World,
    ZenohCorrector,
    alive_ids,
    obstacle_message,
    query,
)

log = logging.getLogger("ikq-worker")

SOURCES = {
    "policy": trace_pb2.ACTION_SOURCE_POLICY,
    "corrected": trace_pb2.ACTION_SOURCE_CORRECTED,
    "hold": trace_pb2.ACTION_SOURCE_HOLD,
    "shield": trace_pb2.ACTION_SOURCE_SHIELD,
}
STATUSES = {
    "ok": correction_pb2.CORRECTION_STATUS_OK,
    "truncated": correction_pb2.CORRECTION_STATUS_TRUNCATED,
    "failsafe": correction_pb2.CORRECTION_STATUS_FAILSAFE,
    "evading": correction_pb2.CORRECTION_STATUS_EVADING,
}
# A router identity (deploy/zenoh/make_secrets.py): no '.', which ends it in the names it scopes.
IDENTITY = re.compile(r"[a-z0-9][a-z0-9-]{0,39}")


class EpisodeNotRun(RuntimeError):
    """A job whose episode ran without being what its mode says (every correction refused or
    unanswered): reported as the job's error, never counted as a result."""


def check_it_ran(result, client) -> None:
    """Raise `EpisodeNotRun` when every correction of a corrected episode was refused or went
    unanswered (`client.unanswered`): the arm held still throughout, which says nothing about
    the corrector (a scene the registry refuses, a request it cannot take)."""
    if client.unanswered >= result.corrector_calls > 0:
        first = client.errors[0] if client.errors else "no reply in time"
        raise EpisodeNotRun(
            f"every one of its {result.corrector_calls} corrections was refused or "
            f"unanswered; first: {first}"
        )


class TraceSink:
    """Publishes one `TraceSample` per simulator step on `trace_from(run, job_id, publisher)`.
    In a scene where something moves, a sample also carries the obstacles the step's decision
    saw and, given the job's resolved corrector `params` (corrected mode), each moving one as
    the corrector planned that step against it (`ikinqp.Corrector.planned_against`)."""

    def __init__(self, session, env, run: str, job_id: str, publisher: str, params=None):
        self.env = env
        self.run, self.job_id = run, job_id
        self.publisher = session.declare_publisher(keys.trace_from(run, job_id, publisher))
        self.samples = 0
        self.params = params
        self.core = None
        if params is not None:
            import ikinqp

            self.core = ikinqp.Corrector(env.task.arm.name)

    def __call__(self, **f) -> None:
        env = self.env
        sample = trace_pb2.TraceSample(
            run=self.run,
            job_id=self.job_id,
            step=env.steps,
            t_s=env.steps * env.task.control_timestep,
            distance_m=env.last_distance_m,
            distance_pair=env.last_pair,
            q_rad=env.task.arm_q().tolist(),
            proposed_q_rad=np.asarray(f["proposed_q_rad"]).tolist(),
            executed_q_rad=np.asarray(f["executed_q_rad"]).tolist(),
            source=SOURCES[f["source"]],
            status=STATUSES.get(f["status"], correction_pb2.CORRECTION_STATUS_UNSPECIFIED),
            latency_ms=f["latency_ms"],
            certificate_m=f["certificate_m"],
            scene_version=f["scene_version"],
            from_detour=f.get("from_detour", False),
        )
        scene = f.get("obstacles") or ()
        if any(moves(o) for o in scene):
            sample.obstacles.extend(obstacle_message(o) for o in scene)
            step = f.get("planned_step")
            if self.core is not None and step is not None:
                planned = self.core.planned_against(scene, step, **self.params)
                sample.planned_against.extend(
                    drawn_message(p) for o, p in zip(scene, planned, strict=True) if moves(o)
                )
        self.publisher.put(sample.SerializeToString())
        self.samples += 1

    def close(self) -> None:
        self.publisher.undeclare()


def moves(obstacle: dict) -> bool:
    """Whether an obstacle dict carries a velocity (the corrector then predicts it)."""
    return "velocity_m_s" in obstacle or "a_velocity_m_s" in obstacle


def drawn_message(shape: dict) -> scene_pb2.Obstacle:
    """A shape of `ikinqp.Corrector.planned_against` as an obstacle message to draw: a
    rounded box (`margin_m`) as the box that holds it, its half extents grown by the margin."""
    if shape["kind"] == "box":
        grown = [h + shape["margin_m"] for h in shape["half_extents_m"]]
        shape = {k: v for k, v in shape.items() if k != "margin_m"} | {"half_extents_m": grown}
    return obstacle_message(shape)


def episode_start(spec: jobs_pb2.JobSpec, env) -> trace_pb2.EpisodeStart:
    """What a viewer needs to draw the episode: its scene, goal and buffer."""
    scenario = env.task.scenario
    return trace_pb2.EpisodeStart(
        scenario=spec.scenario_name,
        mode=spec.mode,
        n_points=spec.n_points,
        episode=spec.episode,
        seed=spec.seed,
        obstacles=[
            trace_pb2.EpisodeObstacle(
                obstacle=obstacle_message(o.wire(c)), appear_at_step=o.appear_at_step
            )
            for o, c in zip(scenario.obstacles, env.task.obstacle_centers_m, strict=True)
        ],
        target=obstacle_message(scenario.target.wire(scenario.target.center_m)),
        goal_m=list(scenario.goal_m),
        buffer_m=spec.params.buffer_m,  # a job's parameters are fully resolved
        control_dt_s=env.task.control_timestep,
        robot=env.task.arm.name,
    )


class EpisodeEvents:
    """Publishes an episode's start and end on `episode_events_from(run, job_id, publisher)`;
    blocking, so a viewer never misses them (unlike trace samples, which may be dropped under
    congestion)."""

    def __init__(self, session, run: str, job_id: str, publisher: str):
        self.run, self.job_id = run, job_id
        self.publisher = session.declare_publisher(
            keys.episode_events_from(run, job_id, publisher),
            congestion_control=zenoh.CongestionControl.BLOCK,
        )

    def put(self, **event) -> None:
        msg = trace_pb2.EpisodeEvent(run=self.run, job_id=self.job_id, **event)
        self.publisher.put(msg.SerializeToString())

    def close(self) -> None:
        self.publisher.undeclare()


# Result replies that a retry cannot change.
REFUSED = (
    error_pb2.ERROR_CODE_UNKNOWN_LEASE,
    error_pb2.ERROR_CODE_INVALID_ARGUMENT,
    error_pb2.ERROR_CODE_MALFORMED,
)


class LeaseKeeper(threading.Thread):
    """Renews a lease every third of its duration until stopped."""

    def __init__(self, session, run: str, lease: jobs_pb2.Lease, worker_id: str):
        super().__init__(daemon=True)
        self.session, self.run_name, self.lease, self.worker_id = session, run, lease, worker_id
        self.stopped = threading.Event()

    def run(self) -> None:
        period = max(0.2, self.lease.lease_s / 3)
        req = jobs_pb2.RenewRequest(lease_id=self.lease.lease_id, worker_id=self.worker_id)
        while not self.stopped.wait(period):
            try:
                query(
                    self.session,
                    keys.job_renew(self.run_name, self.worker_id),
                    req.SerializeToString(),
                    jobs_pb2.RenewReply,
                    2.0,
                )
            except ServiceError as e:
                log.warning("cannot renew lease %s: %s", self.lease.lease_id, e)

    def stop(self) -> None:
        self.stopped.set()


# `EpisodeResult` fields whose name differs from the message's.
RESULT_NAMES = {"corrector_latency_ms": "latencies_ms"}


def episode_message(r) -> jobs_pb2.EpisodeResult:
    """The wire form of an `ikq_sim.episode.EpisodeResult`: each field of the message from the
    result's field of its name (`RESULT_NAMES` where they differ), so a field added to both is
    sent without a line here; an optional number the result gives as NaN is left absent."""
    message = jobs_pb2.EpisodeResult()
    for f in message.DESCRIPTOR.fields:
        value = getattr(r, RESULT_NAMES.get(f.name, f.name))
        if f.is_repeated:
            getattr(message, f.name).extend(value)
        elif not (f.has_presence and isinstance(value, float) and math.isnan(value)):
            setattr(message, f.name, value)
    return message


# What a worker needs alive before it leases a job: without them a corrected episode would hold
# where the corrector does not answer, and the scene could not be published.
NEEDED_SERVICES = ("registry", "corrector")


class Worker:
    def __init__(self, session, args, policy):
        self.session = session
        self.args = args
        self.policy = policy  # the default robot's; other robots' are loaded on their first job
        self._policies = {task_model.DEFAULT_ARM: policy}
        self.software = software(self.policy)
        self.world = World(session, args.world, timeout_s=args.registry_timeout_s)
        self.replicas = Replicas()  # corrections spread over the alive correctors
        self._envs: dict[str, object] = {}

    def env_for(self, spec: jobs_pb2.JobSpec):
        """A measured env for the job's scenario, kept for the next job of the same one: only
        the last scenario's, so a worker's memory stays flat over a run of many scenarios (one
        env each held 70 MB; building one takes ~0.1 s, and jobs come cell by cell)."""
        from ikq_sim.env.gym_env import ReachGymEnv
        from ikq_sim.env.scenario import parse
        from ikq_sim.episode import MeasuredEnv

        env = self._envs.get(spec.scenario_toml)
        if env is None:
            doc = tomllib.loads(spec.scenario_toml)
            scenario = parse(doc, source=f"job {spec.job_id}")
            self._envs.clear()  # the last scenario's env goes before the next is built
            gc.collect()
            env = self._envs[spec.scenario_toml] = MeasuredEnv(ReachGymEnv(scenario))
        return env

    def policy_for(self, robot: str):
        """The policy (`--policy`) for `robot`; a PolicyError if it has none."""
        from ikq_sim.policy.load import allowed_modules, load_policy

        if robot not in self._policies:
            self._policies[robot] = policy = load_policy(
                self.args.policy, robot, allowed_modules(self.args.allow_policy)
            )
            # every robot's policy this worker has run, in each result from now on
            self.software.update(
                {f"{key} ({robot})": value for key, value in policy.provenance().items()}
            )
        return self._policies[robot]

    def run_job(self, spec: jobs_pb2.JobSpec) -> jobs_pb2.EpisodeResult:
        from ikq_sim.episode import run_episode

        mode = Mode.from_proto(spec.mode)
        env = self.env_for(spec)
        policy = self.policy_for(env.task.arm.name)
        client = None
        if mode != Mode.BASELINE:
            from google.protobuf.json_format import MessageToDict

            params = MessageToDict(spec.params, preserving_proto_field_name=True)
        if mode == Mode.SHIELD:  # in-process (the service serves no shield), the job's parameters
            from ikq_sim.corrected import LocalCorrector

            client = LocalCorrector(overrides=params, robot=env.task.arm.name)
        elif mode == Mode.CORRECTED:
            client = ZenohCorrector(
                self.session,
                self.world,
                params=spec.params,
                timeout_s=spec.corrector_timeout_s or self.args.corrector_timeout_s,
                replicas=self.replicas,
            )
        sink = events = None
        if self.args.trace:
            sink = TraceSink(
                self.session,
                env,
                spec.run,
                spec.job_id,
                self.args.worker_id,
                params if mode == Mode.CORRECTED else None,
            )
            events = EpisodeEvents(self.session, spec.run, spec.job_id, self.args.worker_id)
        try:
            result = run_episode(
                env,
                policy,
                spec.episode,
                spec.seed,
                mode,
                client,
                spec.n_points,
                sink,
                # announced once reset: the obstacles where this episode placed them
                on_reset=None
                if events is None
                else lambda e: events.put(start=episode_start(spec, e)),
            )
            if events is not None:
                events.put(end=episode_message(result))
        finally:
            if sink is not None:
                sink.close()
                events.close()
        if mode == Mode.CORRECTED and client.errors:
            log.info(
                "%s: %d correction errors, first: %s",
                spec.job_id,
                len(client.errors),
                client.errors[0],
            )
            check_it_ran(result, client)
        return episode_message(result)

    def report(self, run: str, result: jobs_pb2.JobResult) -> None:
        for attempt in range(6):
            try:
                ack = query(
                    self.session,
                    keys.job_result(run, result.worker_id),
                    result.SerializeToString(),
                    jobs_pb2.ResultAck,
                    2.0,
                )
                if ack.duplicate:
                    log.info("%s: already counted (a re-run); ignored", result.job_id)
                return
            except ServiceError as e:
                if e.code in REFUSED:
                    # Not ours any more (the lease expired and went to another worker) or not
                    # a valid result: retrying cannot change the answer.
                    log.error("%s: result refused: %s", result.job_id, e)
                    return
                log.warning("cannot report %s (attempt %d): %s", result.job_id, attempt + 1, e)
                time.sleep(0.5 * (attempt + 1))
        log.error("gave up reporting %s; its lease will expire and it runs again", result.job_id)

    def missing_services(self) -> list[str]:
        """Which of NEEDED_SERVICES has no liveliness token (a corrector withdraws its own
        while no solve finishes); the alive correctors become the next job's replicas."""
        missing = []
        for service in NEEDED_SERVICES:
            ids = alive_ids(self.session, service)
            if service == "corrector":
                self.replicas.update(ids)
            if not ids:
                missing.append(service)
        return missing

    def lease(self):
        me = self.args.worker_id
        key = keys.job_lease(self.args.run, me) if self.args.run else keys.job_lease_any(me)
        req = jobs_pb2.LeaseRequest(worker_id=self.args.worker_id).SerializeToString()
        for reply in self.session.get(key, payload=req, timeout=2.0):
            if reply.ok is None:
                continue
            out = jobs_pb2.LeaseReply.FromString(reply.ok.payload.to_bytes())
            return out
        return None

    def loop(self) -> int:
        args = self.args
        done_jobs = 0
        idle_since = time.monotonic()
        waiting_for: list[str] = []
        while args.max_jobs == 0 or done_jobs < args.max_jobs:
            missing = self.missing_services()
            if missing:
                if missing != waiting_for:
                    log.info("waiting for %s before leasing a job", " and ".join(missing))
                waiting_for = missing
                if args.idle_exit_s and time.monotonic() - idle_since > args.idle_exit_s:
                    log.info("no %s for %.0f s: exiting", " and ".join(missing), args.idle_exit_s)
                    return 0
                time.sleep(0.5)
                continue
            if waiting_for:
                log.info("%s alive: leasing", " and ".join(waiting_for))
                waiting_for = []
            reply = self.lease()
            if reply is None or reply.WhichOneof("outcome") != "lease":
                if reply is not None and reply.no_job.finished and not args.keep_running:
                    log.info("run finished after %d jobs here", done_jobs)
                    return 0
                if reply is not None:
                    idle_since = time.monotonic()
                elif args.idle_exit_s and time.monotonic() - idle_since > args.idle_exit_s:
                    log.info("no orchestrator for %.0f s: exiting", args.idle_exit_s)
                    return 0
                wait = reply.no_job.retry_after_s if reply is not None else 0.5
                time.sleep(min(max(wait, 0.05), 2.0))
                continue
            idle_since = time.monotonic()
            lease = reply.lease
            spec = lease.job
            keeper = LeaseKeeper(self.session, spec.run, lease, args.worker_id)
            keeper.start()
            result = jobs_pb2.JobResult(
                lease_id=lease.lease_id, job_id=spec.job_id, worker_id=args.worker_id
            )
            try:
                t0 = time.perf_counter()
                result.episode.CopyFrom(self.run_job(spec))
                log.info(
                    "%s: %s, collided=%s success=%s closest=%.4f m (%.1f s)",
                    spec.job_id,
                    Mode.from_proto(spec.mode),
                    result.episode.collided,
                    result.episode.success,
                    result.episode.min_distance_m,
                    time.perf_counter() - t0,
                )
            except Exception as e:  # noqa: BLE001 - reported: the orchestrator retries the job
                log.exception("%s failed", spec.job_id)
                result.error = f"{type(e).__name__}: {e}"
            finally:
                keeper.stop()
            result.software.update(self.software)  # after the job: its robot's policy too
            self.report(spec.run, result)
            done_jobs += 1
        return 0


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        prog="ikq-worker", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_version_flag(p)
    p.add_argument("--run", default=None, help="serve only this run (default: any run)")
    p.add_argument("--worker-id", default=None, help="unique id (default: <host>-<pid>)")
    p.add_argument("--world", default=None, help="registry world name (default: the worker id)")
    p.add_argument(
        "--world-prefix",
        default="",
        help="prepended to the world name (before --identity's scope)",
    )
    p.add_argument(
        "--identity",
        default=None,
        help="the router identity this worker joins as (deploy/zenoh/make_secrets.py): its id "
        "and world then start with '<identity>.', the only names that identity's access control "
        "lets it use (its liveliness token, trace keys and worlds)",
    )
    p.add_argument(
        "--policy",
        default=None,
        metavar="SPEC",
        help="the policy to run: an exported actor (.npz) or module:factory, factory(robot) "
        "from a module on PYTHONPATH returning an object with act(obs) (see "
        "ikq_sim.policy.load); default: the robot's shipped policy",
    )
    p.add_argument(
        "--allow-policy",
        default=None,
        metavar="MODULES",
        help="the only modules a module:factory policy may come from (comma-separated; a name "
        "allows its submodules; '*' allows any); default: $IKQ_ALLOW_POLICY, else the shipped "
        "factories (random_policy, goal_seeker)",
    )
    p.add_argument("--max-jobs", type=int, default=0, help="exit after N jobs (0 = no limit)")
    p.add_argument(
        "--idle-exit-s",
        type=float,
        default=60.0,
        help="exit after this long without an orchestrator (0 = never)",
    )
    p.add_argument("--keep-running", action="store_true", help="stay when a run finishes")
    p.add_argument(
        "--no-trace", dest="trace", action="store_false", help="publish no traces or episode events"
    )
    p.add_argument(
        "--corrector-timeout-s",
        type=float,
        default=0.5,
        help="hold when a correction takes longer (a job may set its own)",
    )
    p.add_argument("--registry-timeout-s", type=float, default=1.0)
    p.add_argument("--log-level", default="INFO")
    p.add_argument(
        "--check-scenarios",
        action="store_true",
        help="only check scenarios: read [{source, toml}, ...] as JSON on stdin, name each "
        "broken one by source and field on stderr, exit 2 if any (ikq-orchestrator check)",
    )
    add_zenoh_args(p)
    args = p.parse_args(argv)
    if args.identity is not None and not IDENTITY.fullmatch(args.identity):
        p.error(f"--identity {args.identity!r}: use 1 to 40 of a-z 0-9 - (no '.')")
    scope = f"{args.identity}." if args.identity else ""
    bare_id = args.worker_id or instance_id()
    args.worker_id = bare_id if bare_id.startswith(scope) else scope + bare_id
    world = args.world_prefix + (args.world or bare_id)
    args.world = world if world.startswith(scope) else scope + world
    try:
        keys.check_chunk("worker id", args.worker_id)
        if args.run:
            keys.check_chunk("run", args.run)
        keys.check_chunk("world", args.world)
    except ValueError as e:
        p.error(str(e))
    for name in ("corrector_timeout_s", "registry_timeout_s"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0):
            p.error(f"--{name.replace('_', '-')} must be > 0")
    return args


def check_scenarios(text: str) -> list[str]:
    """What is wrong with each scenario of `[{"source": ..., "toml": ...}, ...]`: one message
    per broken scenario, naming its source and the field (the parser the episodes use)."""
    from ikq_sim.env.scenario import ScenarioError, parse

    try:
        entries = json.loads(text)
    except json.JSONDecodeError as e:
        return [f"--check-scenarios: stdin is not JSON: {e}"]
    if not isinstance(entries, list) or not all(isinstance(x, dict) for x in entries):
        return ["--check-scenarios: stdin must be a JSON list of {source, toml} objects"]
    from ikq_sim.corrected import start_problem

    problems = []
    for entry in entries:
        source = entry.get("source", "<unnamed>")
        try:
            problem = start_problem(parse(tomllib.loads(entry["toml"]), source))
        except (ScenarioError, tomllib.TOMLDecodeError, KeyError, TypeError) as e:
            problem = str(e)
        if problem is not None:
            problems.append(f"scenario {source}: {problem}")
    return problems


def check_policy(spec: str | None, allow: str | None = None) -> list[str]:
    """What is wrong with the policy a worker would run (`--policy`, default the shipped one):
    it must be allowed (`--allow-policy`), load, and take the task's observation and give its
    action."""
    from ikq_sim.policy.load import PolicyError, allowed_modules, load_policy

    try:
        load_policy(spec, allow=allowed_modules(allow))
    except PolicyError as e:
        return [str(e)]
    return []


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.check_scenarios:
        problems = check_scenarios(sys.stdin.read()) + check_policy(args.policy, args.allow_policy)
        for line in problems:
            print(line, file=sys.stderr)
        return 2 if problems else 0
    logging.basicConfig(
        level=args.log_level.upper(),
        format=f"%(asctime)s %(levelname)s {args.worker_id}: %(message)s",
        stream=sys.stderr,
    )
    from threadpoolctl import threadpool_limits

    from ikq_sim.policy.load import PolicyError, allowed_modules, load_policy

    # A worker runs one episode at a time, beside others on the same cores: BLAS threads for
    # the policy's small matrices only contend with them (two workers on two cores: single
    # imagined-policy rollouts of 30 ms took 0.9 s, FINDINGS.md).
    threadpool_limits(1)
    try:
        # before joining: a broken or forbidden policy runs no job
        policy = load_policy(args.policy, allow=allowed_modules(args.allow_policy))
    except PolicyError as e:
        print(f"ikq-worker: {e}", file=sys.stderr)
        return 2
    try:
        session = open_session(args)
    except Exception as e:  # noqa: BLE001 - zenoh raises plain exceptions
        print(f"ikq-worker: cannot open the zenoh session: {e}", file=sys.stderr)
        return 2
    token = session.liveliness().declare_token(keys.alive("worker", args.worker_id))
    try:
        return Worker(session, args, policy).loop()
    except KeyboardInterrupt:
        return 130
    finally:
        token.undeclare()
        session.close()


if __name__ == "__main__":
    sys.exit(main())
