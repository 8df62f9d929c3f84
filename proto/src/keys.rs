//! The Zenoh key-expression catalogue: every key any service or worker uses is built here (and
//! in its Python twin, `ikq_sim.keys`; both are tested against `proto/keys.golden.json`).
//! See `proto/KEYS.md` for who talks to whom on each key.
//!
//! Request/reply, pub/sub, trace and liveliness traffic live in sibling branches under
//! `ikq/v1/`, so a wildcard subscriber never mixes them.

/// The version chunk every key starts with.
pub const ROOT: &str = "ikq/v1";

/// A name that cannot be one chunk of a key expression.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid {what} {name:?}: use 1 to 128 of A-Z a-z 0-9 _ - . (no '/', '*', '$', '?', '#')")]
pub struct InvalidName {
    pub what: &'static str,
    pub name: String,
}

/// Check that `name` is a plain key chunk (worlds, runs, job ids, service ids).
pub fn check_chunk(what: &'static str, name: &str) -> Result<(), InvalidName> {
    let ok = !name.is_empty()
        && name.len() <= 128
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'));
    if ok {
        Ok(())
    } else {
        Err(InvalidName {
            what,
            name: name.to_owned(),
        })
    }
}

fn key(
    what: &'static str,
    name: &str,
    f: impl FnOnce(&str) -> String,
) -> Result<String, InvalidName> {
    check_chunk(what, name)?;
    Ok(f(name))
}

/// Registry queryable: apply a `SceneUpdate` to `world`, reply the new `Scene`.
pub fn scene_update(world: &str) -> Result<String, InvalidName> {
    key("world", world, |w| format!("{ROOT}/registry/{w}/update"))
}

/// Registry queryable: reply `world`'s current `Scene`.
pub fn scene_snapshot(world: &str) -> Result<String, InvalidName> {
    key("world", world, |w| format!("{ROOT}/registry/{w}/snapshot"))
}

/// The registry's declaration covering every world's `scene_update`.
pub fn scene_update_all() -> String {
    format!("{ROOT}/registry/*/update")
}

/// The registry's declaration covering every world's `scene_snapshot`.
pub fn scene_snapshot_all() -> String {
    format!("{ROOT}/registry/*/snapshot")
}

/// The world named by a `scene_update`, `scene_snapshot` or `scene_changes` key.
pub fn world_of(key: &str) -> Option<&str> {
    let rest = key.strip_prefix(ROOT)?.strip_prefix('/')?;
    let world = match rest.split('/').collect::<Vec<_>>()[..] {
        ["registry", w, "update" | "snapshot"] | ["scene", w] => w,
        _ => return None,
    };
    check_chunk("world", world).ok().map(|_| world)
}

/// Registry publication: every new `Scene` of `world`.
pub fn scene_changes(world: &str) -> Result<String, InvalidName> {
    key("world", world, |w| format!("{ROOT}/scene/{w}"))
}

/// Subscription to every world's scene changes.
pub fn scene_changes_all() -> String {
    format!("{ROOT}/scene/*")
}

/// Corrector queryable: `CorrectionRequest` in, `CorrectionReply` out.
pub fn correct() -> String {
    format!("{ROOT}/corrector/correct")
}

/// The selector parameter that names the one corrector replica that answers.
pub const REPLICA_PARAM: &str = "replica";

/// A correction for one corrector replica (its liveliness id): `correct()` with
/// `?replica=<id>`; asked of every corrector, answered only by that one.
pub fn correct_at(replica: &str) -> Result<String, InvalidName> {
    key("corrector id", replica, |r| {
        format!("{ROOT}/corrector/correct?{REPLICA_PARAM}={r}")
    })
}

/// Whether the corrector `id` answers a query whose selector names `replica` (none: any
/// corrector answers).
pub fn addressed_to(replica: Option<&str>, id: &str) -> bool {
    replica.is_none_or(|r| r == id)
}

/// A worker's lease request (`LeaseRequest` in, `LeaseReply` out), asked as the worker `worker`
/// (its id, a chunk of its own: a router's access control confines each worker identity `X` to
/// the ids `X.*`, so the orchestrator can count leases per identity, SEC-9).
pub fn job_lease(run: &str, worker: &str) -> Result<String, InvalidName> {
    check_chunk("run", run)?;
    key("worker id", worker, |w| {
        format!("{ROOT}/jobs/{run}/lease/{w}")
    })
}

/// A worker that serves whichever run is going on.
pub fn job_lease_any(worker: &str) -> Result<String, InvalidName> {
    key("worker id", worker, |w| format!("{ROOT}/jobs/*/lease/{w}"))
}

/// A worker's renewal (`RenewRequest` in, `RenewReply` out).
pub fn job_renew(run: &str, worker: &str) -> Result<String, InvalidName> {
    check_chunk("run", run)?;
    key("worker id", worker, |w| {
        format!("{ROOT}/jobs/{run}/renew/{w}")
    })
}

/// A worker's result (`JobResult` in, `ResultAck` out).
pub fn job_result(run: &str, worker: &str) -> Result<String, InvalidName> {
    check_chunk("run", run)?;
    key("worker id", worker, |w| {
        format!("{ROOT}/jobs/{run}/result/{w}")
    })
}

/// The orchestrator's queryables for `run`: every worker's leases, renewals and results.
pub fn job_leases(run: &str) -> Result<String, InvalidName> {
    key("run", run, |r| format!("{ROOT}/jobs/{r}/lease/*"))
}

pub fn job_renewals(run: &str) -> Result<String, InvalidName> {
    key("run", run, |r| format!("{ROOT}/jobs/{r}/renew/*"))
}

pub fn job_results(run: &str) -> Result<String, InvalidName> {
    key("run", run, |r| format!("{ROOT}/jobs/{r}/result/*"))
}

/// The worker id a job query was asked as (its last chunk, a plain name: a wildcard or anything
/// else is None), whatever the run chunk says.
pub fn job_worker_of(key: &str) -> Option<&str> {
    let rest = key.strip_prefix(ROOT)?.strip_prefix('/')?;
    let worker = match rest.split('/').collect::<Vec<_>>()[..] {
        ["jobs", _, "lease" | "renew" | "result", w] => w,
        _ => return None,
    };
    check_chunk("worker id", worker).ok().map(|_| worker)
}

/// The identity a worker id belongs to: its part before the first '.' (the router's scope).
pub fn identity_of(id: &str) -> &str {
    id.split_once('.').map_or(id, |(identity, _)| identity)
}

/// Worker publication: the `TraceSample`s of one episode, published by the worker `publisher`
/// (its id). The publisher is a chunk of its own so that a router's access control can confine
/// each worker identity `X` to the publishers `X.*` (`deploy/zenoh/make_secrets.py`).
pub fn trace_from(run: &str, job_id: &str, publisher: &str) -> Result<String, InvalidName> {
    check_chunk("run", run)?;
    check_chunk("job id", job_id)?;
    key("publisher", publisher, |p| {
        format!("{ROOT}/trace/{run}/{job_id}/{p}")
    })
}

/// Subscription to one episode's trace, whichever worker publishes it (a job re-run after an
/// expired lease has another publisher).
pub fn trace(run: &str, job_id: &str) -> Result<String, InvalidName> {
    check_chunk("run", run)?;
    key("job id", job_id, |j| format!("{ROOT}/trace/{run}/{j}/*"))
}

/// Subscription to every trace.
pub fn trace_all() -> String {
    format!("{ROOT}/trace/**")
}

/// Subscription to the traces of one run.
pub fn trace_run(run: &str) -> Result<String, InvalidName> {
    key("run", run, |r| format!("{ROOT}/trace/{r}/*/*"))
}

/// Worker publication: an episode's `EpisodeEvent`s (its start, then its end), published by the
/// worker `publisher` (as in [`trace_from`]).
pub fn episode_events_from(
    run: &str,
    job_id: &str,
    publisher: &str,
) -> Result<String, InvalidName> {
    check_chunk("run", run)?;
    check_chunk("job id", job_id)?;
    key("publisher", publisher, |p| {
        format!("{ROOT}/episode/{run}/{job_id}/{p}")
    })
}

/// Subscription to one episode's events, whichever worker publishes them.
pub fn episode_events(run: &str, job_id: &str) -> Result<String, InvalidName> {
    check_chunk("run", run)?;
    key("job id", job_id, |j| format!("{ROOT}/episode/{run}/{j}/*"))
}

/// Subscription to every episode's events.
pub fn episode_events_all() -> String {
    format!("{ROOT}/episode/**")
}

/// Subscription to the episode events of one run.
pub fn episode_events_run(run: &str) -> Result<String, InvalidName> {
    key("run", run, |r| format!("{ROOT}/episode/{r}/*/*"))
}

/// Liveliness token of a running service (`registry`, `corrector`, `orchestrator`, `worker`).
pub fn alive(service: &str, id: &str) -> Result<String, InvalidName> {
    check_chunk("service", service)?;
    key("service id", id, |i| format!("{ROOT}/alive/{service}/{i}"))
}

/// Every live instance of a service.
pub fn alive_all(service: &str) -> Result<String, InvalidName> {
    key("service", service, |s| format!("{ROOT}/alive/{s}/*"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The catalogue against the golden file that the Python twin is tested against too.
    #[test]
    #[allow(clippy::unwrap_used)]
    fn keys_match_the_golden_file() {
        let golden: serde_json::Value =
            serde_json::from_str(include_str!("../keys.golden.json")).unwrap();
        let keys = golden["keys"].as_object().unwrap();
        let ours = [
            ("scene_update(w3)", scene_update("w3").unwrap()),
            ("scene_snapshot(w3)", scene_snapshot("w3").unwrap()),
            ("scene_changes(w3)", scene_changes("w3").unwrap()),
            ("scene_changes_all()", scene_changes_all()),
            ("scene_update_all()", scene_update_all()),
            ("scene_snapshot_all()", scene_snapshot_all()),
            ("correct()", correct()),
            ("correct_at(host-1-42)", correct_at("host-1-42").unwrap()),
            (
                "job_lease(table1,w.h-1)",
                job_lease("table1", "w.h-1").unwrap(),
            ),
            ("job_lease_any(w.h-1)", job_lease_any("w.h-1").unwrap()),
            (
                "job_renew(table1,w.h-1)",
                job_renew("table1", "w.h-1").unwrap(),
            ),
            (
                "job_result(table1,w.h-1)",
                job_result("table1", "w.h-1").unwrap(),
            ),
            ("job_leases(table1)", job_leases("table1").unwrap()),
            ("job_renewals(table1)", job_renewals("table1").unwrap()),
            ("job_results(table1)", job_results("table1").unwrap()),
            (
                "trace_from(table1,middle--ikinqp-rl--n7--e3,worker.host-1-42)",
                trace_from("table1", "middle--ikinqp-rl--n7--e3", "worker.host-1-42").unwrap(),
            ),
            (
                "trace(table1,middle--ikinqp-rl--n7--e3)",
                trace("table1", "middle--ikinqp-rl--n7--e3").unwrap(),
            ),
            ("trace_all()", trace_all()),
            ("trace_run(table1)", trace_run("table1").unwrap()),
            (
                "episode_events_from(table1,middle--ikinqp-rl--n7--e3,worker.host-1-42)",
                episode_events_from("table1", "middle--ikinqp-rl--n7--e3", "worker.host-1-42")
                    .unwrap(),
            ),
            (
                "episode_events(table1,middle--ikinqp-rl--n7--e3)",
                episode_events("table1", "middle--ikinqp-rl--n7--e3").unwrap(),
            ),
            ("episode_events_all()", episode_events_all()),
            (
                "episode_events_run(table1)",
                episode_events_run("table1").unwrap(),
            ),
            (
                "alive(corrector,host-1)",
                alive("corrector", "host-1").unwrap(),
            ),
            ("alive_all(corrector)", alive_all("corrector").unwrap()),
        ];
        assert_eq!(ours.len(), keys.len(), "the golden file lists other keys");
        for (call, key) in ours {
            assert_eq!(keys[call].as_str(), Some(key.as_str()), "{call}");
        }
    }

    #[test]
    fn a_replica_answers_what_names_it_or_no_replica() {
        assert!(addressed_to(None, "a-1"));
        assert!(addressed_to(Some("a-1"), "a-1"));
        assert!(!addressed_to(Some("a-2"), "a-1"));
        assert!(correct_at("a;b").is_err() && correct_at("").is_err());
    }

    #[test]
    fn names_that_are_not_one_chunk_are_refused() {
        for bad in ["", "a/b", "*", "w$1", "a?", "x#", "é", &"x".repeat(129)] {
            assert!(scene_update(bad).is_err(), "{bad:?}");
            assert!(trace("run", bad).is_err(), "{bad:?}");
            assert!(trace_from("run", "job", bad).is_err(), "{bad:?}");
            assert!(episode_events_from("run", bad, "w.1").is_err(), "{bad:?}");
        }
        assert!(check_chunk("world", "worker-3_a.b").is_ok());
    }

    #[test]
    fn the_world_is_read_back_from_its_keys() {
        for key in [
            scene_update("w-1"),
            scene_snapshot("w-1"),
            scene_changes("w-1"),
        ] {
            let key = key.unwrap_or_default();
            assert_eq!(world_of(&key), Some("w-1"));
        }
        for key in [
            "ikq/v1/registry/*/update",
            "ikq/v1/jobs/x/lease",
            "ikq/v2/scene/w",
            "",
        ] {
            assert_eq!(world_of(key), None, "{key}");
        }
    }
}
