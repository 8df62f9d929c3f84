"""The worker's side of the services: its world in the obstacle registry, and the corrector
reached over Zenoh with the same `solve(request: Request) -> Correction | None` interface as the
local in-process client (`ikq_sim.corrected.LocalCorrector`), so Algorithm 1 runs unchanged.

Consistency: every correction names the scene version the registry stamped on this world's
latest obstacles; the obstacles are re-published before the request whenever they change (an
obstacle appearing mid-episode) and whenever the corrector says the registry lost them or has
another version. No answer in time, or any error, returns None or `rejected`: the arm holds.

Several `ikq-corrector serve` replicas: with a `Replicas`, each request names one alive
corrector in turn (`keys.correct_at`), is asked of all and answered by that one, so the load
spreads; a replica that does not answer in time is skipped until the worker next looks at the
alive ones, before its next job (the arm holds for that one request, as with a single
corrector)."""

from __future__ import annotations

import logging

import zenoh

from ikq_sim import keys
from ikq_sim.correction import Correction, Request
from ikq_sim.proto import correction_pb2, error_pb2, params_pb2, scene_pb2

log = logging.getLogger("ikq_sim.remote")

REPUBLISH_CODES = (error_pb2.ERROR_CODE_UNKNOWN_WORLD, error_pb2.ERROR_CODE_SCENE_VERSION_MISMATCH)


class ServiceError(RuntimeError):
    """A typed error reply (`ikq.v1.Error`) or no reply at all (`code` None)."""

    def __init__(self, message: str, code: int | None = None, field: str = ""):
        super().__init__(message)
        self.code = code
        self.field = field


def query(session, key: str, payload: bytes, reply_type, timeout_s: float, spread: bool = False):
    """One request/reply: the decoded first reply, or ServiceError (typed, or timeout).
    `spread`: ask every matching queryable and take the first reply as it comes (a selector
    that names the one replica that answers)."""
    extra = (
        {"target": zenoh.QueryTarget.ALL, "consolidation": zenoh.ConsolidationMode.NONE}
        if spread
        else {}
    )
    for reply in session.get(key, payload=payload, timeout=timeout_s, **extra):
        if reply.ok is not None:
            return reply_type.FromString(reply.ok.payload.to_bytes())
        err = error_pb2.Error()
        try:
            err.ParseFromString(reply.err.payload.to_bytes())
        except Exception as e:  # noqa: BLE001 - a non-ikq error reply
            raise ServiceError(f"{key}: undecodable error reply: {e}") from e
        code = (
            error_pb2.ErrorCode.Name(err.code)
            if err.code in error_pb2.ErrorCode.values()
            else err.code
        )
        raise ServiceError(f"{key}: {code}: {err.field} {err.message}".strip(), err.code, err.field)
    raise ServiceError(f"{key}: no reply within {timeout_s} s")


def obstacle_message(o: dict) -> scene_pb2.Obstacle:
    """An obstacle dict in the corrector's JSON form (`ikq_sim.env.scenario`'s `wire()`, with a
    moving one's velocity and bounds from `ReachEnv.obstacle_motion`) as its message: the
    schema's own field names, so the dict and the message cannot drift apart; a key the message
    lacks is refused naming it (the registry checks each kind's fields, naming them)."""
    fields = scene_pb2.Obstacle.DESCRIPTOR.fields_by_name
    unknown = sorted(set(o) - set(fields))
    if unknown:
        raise ValueError(f"obstacle {o.get('id')!r}: {unknown[0]}: not a field of ikq.v1.Obstacle")
    repeated = {k for k, f in fields.items() if f.is_repeated}
    return scene_pb2.Obstacle(
        **{k: list(v) if k in repeated else v for k, v in o.items() if v is not None}
    )


class World:
    """This worker's world in the registry: publishes the obstacles when they change and
    remembers the version the registry stamped."""

    def __init__(self, session, name: str, timeout_s: float = 1.0):
        self.session = session
        self.name = keys.check_chunk("world", name)
        self.timeout_s = timeout_s
        self.version: int | None = None
        self._published: list | None = None

    def invalidate(self) -> None:
        self.version, self._published = None, None

    def sync(self, obstacles: list[dict]) -> int:
        """Publish `obstacles` (the whole set) unless the registry already holds exactly them;
        returns the version to name in corrections. Raises ServiceError."""
        canon = sorted(obstacle_message(o).SerializeToString(deterministic=True) for o in obstacles)
        if self.version is not None and canon == self._published:
            return self.version
        update = scene_pb2.SceneUpdate(
            replace=True, upsert=[obstacle_message(o) for o in obstacles]
        )
        scene = query(
            self.session,
            keys.scene_update(self.name),
            update.SerializeToString(),
            scene_pb2.Scene,
            self.timeout_s,
        )
        self.version, self._published = scene.version, canon
        log.debug("world %s: %d obstacles at version %d", self.name, len(obstacles), scene.version)
        return scene.version


def alive_ids(session, service: str, timeout_s: float = 1.0) -> list[str]:
    """The ids of the live instances of `service` (their `keys.alive` tokens), sorted."""
    key = keys.alive_all(service)
    prefix = key[:-1]
    ids = set()
    for reply in session.liveliness().get(key, timeout=timeout_s):
        if reply.ok is not None and str(reply.ok.key_expr).startswith(prefix):
            ids.add(str(reply.ok.key_expr)[len(prefix) :])
    return sorted(ids)


class Replicas:
    """The alive correctors, by their liveliness ids (`update`: the worker's look before every
    job), named in turn by `next()`; None while none is known (then any corrector answers)."""

    def __init__(self) -> None:
        self._ids: list[str] = []
        self._turn = 0

    def update(self, ids: list[str]) -> None:
        self._ids = list(ids)

    def next(self) -> str | None:
        if not self._ids:
            return None
        self._turn = (self._turn + 1) % len(self._ids)
        return self._ids[self._turn]

    def skip(self, replica: str) -> None:
        """`replica` did not answer: leave it out until the next look."""
        if replica in self._ids:
            self._ids.remove(replica)


class ZenohCorrector:
    """`ikq-corrector serve` over Zenoh, for `ikq_sim.corrected.run_corrected`; with `replicas`,
    spread over the alive correctors."""

    def __init__(
        self,
        session,
        world: World,
        params=None,
        timeout_s: float = 0.5,
        replicas: Replicas | None = None,
    ):
        from google.protobuf.json_format import MessageToDict

        self.session = session
        self.world = world
        # Sent with every request; absent fields are the robot's defaults on the corrector.
        self.params_msg = params if params is not None else params_pb2.CorrectorParams()
        # What the loop reads (buffer, clip): a job's parameters are fully resolved.
        self.params = MessageToDict(self.params_msg, preserving_proto_field_name=True)
        self.timeout_s = timeout_s
        self.replicas = replicas
        self.errors: list[str] = []
        self.unanswered = 0  # calls refused or not answered in time (the arm held)

    def solve(self, request: Request) -> Correction | None:
        for _attempt in range(2):
            try:
                version = self.world.sync(list(request.obstacles))
                msg = request.message(self.world.name, version, self.params_msg)
                replica = self.replicas.next() if self.replicas is not None else None
                rep = query(
                    self.session,
                    keys.correct() if replica is None else keys.correct_at(replica),
                    msg.SerializeToString(),
                    correction_pb2.CorrectionReply,
                    self.timeout_s,
                    spread=replica is not None,
                )
                return Correction.from_message(rep)
            except ServiceError as e:
                self.errors.append(str(e))
                if e.code in REPUBLISH_CODES:
                    self.world.invalidate()  # the registry lost or changed it: publish again
                    continue
                if e.code is None:
                    if replica is not None:
                        self.replicas.skip(replica)
                    self.unanswered += 1
                    return None  # no answer in time: hold
                self.unanswered += 1
                return Correction.rejected(str(e))
        self.unanswered += 1
        return None
