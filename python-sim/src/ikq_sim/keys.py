"""The Zenoh key-expression catalogue, Python twin of the Rust `ikq_proto::keys` (both are tested
against `proto/keys.golden.json`; see `proto/KEYS.md`). No other module writes a key string."""

from __future__ import annotations

import re

ROOT = "ikq/v1"
_CHUNK = re.compile(r"^[A-Za-z0-9_.\-]{1,128}$")


def check_chunk(what: str, name: str) -> str:
    if not isinstance(name, str) or not _CHUNK.match(name):
        raise ValueError(
            f"invalid {what} {name!r}: use 1 to 128 of A-Z a-z 0-9 _ - . "
            "(no '/', '*', '$', '?', '#')"
        )
    return name


def scene_update(world: str) -> str:
    return f"{ROOT}/registry/{check_chunk('world', world)}/update"


def scene_snapshot(world: str) -> str:
    return f"{ROOT}/registry/{check_chunk('world', world)}/snapshot"


def scene_update_all() -> str:
    return f"{ROOT}/registry/*/update"


def scene_snapshot_all() -> str:
    return f"{ROOT}/registry/*/snapshot"


def scene_changes(world: str) -> str:
    return f"{ROOT}/scene/{check_chunk('world', world)}"


def scene_changes_all() -> str:
    return f"{ROOT}/scene/*"


def correct() -> str:
    return f"{ROOT}/corrector/correct"


REPLICA_PARAM = "replica"


def correct_at(replica: str) -> str:
    """`correct()` for one corrector replica (its liveliness id): asked of every corrector,
    answered only by that one."""
    return f"{ROOT}/corrector/correct?{REPLICA_PARAM}={check_chunk('corrector id', replica)}"


def job_lease(run: str, worker: str) -> str:
    """A worker's lease request, asked as the worker `worker` (its id, a chunk of its own: a
    router confines each worker identity X to the ids `X.*`, SEC-9)."""
    return f"{ROOT}/jobs/{check_chunk('run', run)}/lease/{check_chunk('worker id', worker)}"


def job_lease_any(worker: str) -> str:
    """A worker's lease request for whichever run is going on."""
    return f"{ROOT}/jobs/*/lease/{check_chunk('worker id', worker)}"


def job_renew(run: str, worker: str) -> str:
    return f"{ROOT}/jobs/{check_chunk('run', run)}/renew/{check_chunk('worker id', worker)}"


def job_result(run: str, worker: str) -> str:
    return f"{ROOT}/jobs/{check_chunk('run', run)}/result/{check_chunk('worker id', worker)}"


def job_leases(run: str) -> str:
    """The orchestrator's queryables for `run`: every worker's leases, renewals, results."""
    return f"{ROOT}/jobs/{check_chunk('run', run)}/lease/*"


def job_renewals(run: str) -> str:
    return f"{ROOT}/jobs/{check_chunk('run', run)}/renew/*"


def job_results(run: str) -> str:
    return f"{ROOT}/jobs/{check_chunk('run', run)}/result/*"


def trace_from(run: str, job_id: str, publisher: str) -> str:
    """A worker's publication: one episode's `TraceSample`s, published by the worker `publisher`
    (its id; a router may confine each worker identity X to the publishers `X.*`)."""
    run, job_id = check_chunk("run", run), check_chunk("job id", job_id)
    return f"{ROOT}/trace/{run}/{job_id}/{check_chunk('publisher', publisher)}"


def trace(run: str, job_id: str) -> str:
    """Subscription to one episode's trace, whichever worker publishes it."""
    return f"{ROOT}/trace/{check_chunk('run', run)}/{check_chunk('job id', job_id)}/*"


def trace_all() -> str:
    return f"{ROOT}/trace/**"


def trace_run(run: str) -> str:
    return f"{ROOT}/trace/{check_chunk('run', run)}/*/*"


def episode_events_from(run: str, job_id: str, publisher: str) -> str:
    """A worker's publication: one episode's `EpisodeEvent`s (as `trace_from`)."""
    run, job_id = check_chunk("run", run), check_chunk("job id", job_id)
    return f"{ROOT}/episode/{run}/{job_id}/{check_chunk('publisher', publisher)}"


def episode_events(run: str, job_id: str) -> str:
    """Subscription to one episode's events, whichever worker publishes them."""
    return f"{ROOT}/episode/{check_chunk('run', run)}/{check_chunk('job id', job_id)}/*"


def episode_events_all() -> str:
    return f"{ROOT}/episode/**"


def episode_events_run(run: str) -> str:
    return f"{ROOT}/episode/{check_chunk('run', run)}/*/*"


def alive(service: str, instance: str) -> str:
    return f"{ROOT}/alive/{check_chunk('service', service)}/{check_chunk('service id', instance)}"


def alive_all(service: str) -> str:
    return f"{ROOT}/alive/{check_chunk('service', service)}/*"
