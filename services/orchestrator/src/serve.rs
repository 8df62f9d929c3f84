//! The orchestrator's Zenoh side: lease, renew and result queryables for one run, a progress
//! bar, and the run's end (every job counted or given up).
//!
//! Each handler is a plain function over the job table ([`on_lease`], [`on_renew`],
//! [`on_result`]); the loop only moves bytes. A result or error is journaled (fsync'd) before
//! it is acknowledged (REL-1). Payloads are bounded (SEC-10).

use std::time::{Duration, Instant};

use ikq_common::answer;
use ikq_proto::{
    JobResult, LeaseReply, LeaseRequest, NoJob, RenewReply, RenewRequest, ResultAck, keys,
    lease_reply,
};

use crate::jobs::{Attempt, Grant, JobTable};
use crate::journal::Journal;
use crate::result_check::MAX_RESULT_BYTES;

/// Largest lease or renewal request (bytes).
pub const MAX_SMALL_BYTES: usize = 4 * 1024;

/// How a run ended.
#[derive(Debug)]
pub enum End {
    /// Every job has its result or was given up.
    Finished,
    /// Stopped from outside (Ctrl-C) before the end.
    Interrupted,
}

fn progress(total: usize, show: bool) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(total as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} episodes {elapsed_precise} eta {eta} {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar
}

/// How often a run whose stderr is not a terminal (a log file, CI) logs one progress line; a
/// terminal gets the live bar instead.
const PROGRESS_LOG_EVERY: Duration = Duration::from_secs(15);

/// One progress line for a log: counted of total, the rate since serving began (episodes per
/// minute, from `done_at_start` counted `elapsed` ago) and the time left at that rate.
pub fn progress_line(done: usize, total: usize, done_at_start: usize, elapsed: Duration) -> String {
    let new = done.saturating_sub(done_at_start);
    let minutes = elapsed.as_secs_f64() / 60.0;
    if new == 0 || minutes <= 0.0 {
        return format!("{done}/{total} episodes, rate not yet known");
    }
    let per_min = new as f64 / minutes;
    let left_s = total.saturating_sub(done) as f64 / per_min * 60.0;
    format!("{done}/{total} episodes, {per_min:.1}/min, about {left_s:.0} s left")
}

/// The payload's worker id must be the one the query was asked as (the key's last chunk, which
/// behind the router only the worker's own identity can use, SEC-9).
pub fn check_asked_as(key: &str, worker_id: &str) -> Result<(), ikq_proto::Error> {
    keys::check_chunk("worker id", worker_id)
        .map_err(|e| ikq_proto::Error::invalid("worker_id", e.to_string()))?;
    match keys::job_worker_of(key) {
        Some(w) if w == worker_id => Ok(()),
        asked => Err(ikq_proto::Error::invalid(
            "worker_id",
            format!(
                "{worker_id:?} is not the worker this query was asked as ({})",
                asked.map_or("no plain worker id in the key".into(), |w| format!("{w:?}"))
            ),
        )),
    }
}

/// A lease request asked on `key`.
pub fn on_lease(
    table: &mut JobTable,
    key: &str,
    bytes: &[u8],
    now: Instant,
) -> Result<LeaseReply, ikq_proto::Error> {
    let req = ikq_proto::decode::<LeaseRequest>("LeaseRequest", bytes)?;
    check_asked_as(key, &req.worker_id)?;
    let outcome = match table.lease(&req.worker_id, now) {
        Grant::Lease(l) => {
            tracing::debug!(
                worker = req.worker_id,
                job = l.job.as_ref().map(|j| j.job_id.as_str()),
                "leased"
            );
            lease_reply::Outcome::Lease(*l)
        }
        Grant::Wait(d) => lease_reply::Outcome::NoJob(NoJob {
            finished: false,
            retry_after_s: d.as_secs_f64(),
        }),
        Grant::Finished => lease_reply::Outcome::NoJob(NoJob {
            finished: true,
            retry_after_s: 0.0,
        }),
    };
    Ok(LeaseReply {
        outcome: Some(outcome),
    })
}

/// A renewal asked on `key`.
pub fn on_renew(
    table: &mut JobTable,
    key: &str,
    bytes: &[u8],
    now: Instant,
) -> Result<RenewReply, ikq_proto::Error> {
    let req = ikq_proto::decode::<RenewRequest>("RenewRequest", bytes)?;
    check_asked_as(key, &req.worker_id)?;
    let d = table.renew(&req.lease_id, &req.worker_id, now)?;
    Ok(RenewReply {
        lease_s: d.as_secs_f64(),
    })
}

/// A result or an error from a lease holder, asked on `key`: checked by the table, journaled,
/// then answered.
pub fn on_result(
    table: &mut JobTable,
    journal: &mut Journal,
    key: &str,
    bytes: &[u8],
) -> Result<ResultAck, ikq_proto::Error> {
    let res = ikq_proto::decode::<JobResult>("JobResult", bytes)?;
    check_asked_as(key, &res.worker_id)?;
    let persist = |journal: &mut Journal, res: &JobResult| {
        journal.append(res).map_err(|e| {
            tracing::error!("cannot write the journal: {e}");
            ikq_proto::Error::new(
                ikq_proto::ErrorCode::Unavailable,
                "",
                format!("the orchestrator cannot record results: {e}"),
            )
        })
    };
    if res.error.is_empty()
        && let Err(problem) = table.holder_result_problem(&res)
    {
        // The holder's result cannot count: that is a failed attempt (the job runs again, up
        // to max_attempts), never an endless re-run.
        let failed = JobResult {
            error: format!("invalid result: {problem}"),
            episode: None,
            ..res
        };
        table.fail_then(
            &failed.lease_id,
            &failed.job_id,
            &failed.worker_id,
            &failed.error,
            || persist(journal, &failed),
        )?;
        tracing::warn!(job = failed.job_id, worker = failed.worker_id, error = %problem, "an invalid result counts as a failed attempt");
        return Err(problem);
    }
    if !res.error.is_empty() {
        let attempt = table.fail_then(
            &res.lease_id,
            &res.job_id,
            &res.worker_id,
            &res.error,
            || persist(journal, &res),
        )?;
        match attempt {
            Attempt::Retry(n) => tracing::warn!(
                job = res.job_id,
                worker = res.worker_id,
                error = res.error,
                attempt = n,
                "a job failed; it runs again"
            ),
            Attempt::GivenUp => tracing::error!(
                job = res.job_id,
                worker = res.worker_id,
                error = res.error,
                "a job failed on every attempt; recorded as failed"
            ),
        }
        return Ok(ResultAck {
            accepted: true,
            duplicate: false,
        });
    }
    // Journaled before it counts: a result the journal could not take is refused (the worker
    // keeps it and asks again) and not counted, so its retry is not a "duplicate".
    let ack = table.complete_result(&res, || persist(journal, &res))?;
    if ack.accepted {
        tracing::debug!(job = res.job_id, worker = res.worker_id, "result counted");
    } else {
        tracing::info!(
            job = res.job_id,
            worker = res.worker_id,
            "duplicate result ignored"
        );
    }
    Ok(ack)
}

/// Serve the run until it ends; keep answering `finished` to late lease requests for
/// `grace` after the last result so workers exit cleanly.
pub async fn serve(
    session: &zenoh::Session,
    run: &str,
    table: &mut JobTable,
    journal: &mut Journal,
    show_progress: bool,
    grace: Duration,
    stop: impl std::future::Future<Output = ()>,
) -> anyhow::Result<End> {
    let err = |e: zenoh::Error| anyhow::anyhow!("zenoh: {e}");
    let leases = session
        .declare_queryable(keys::job_leases(run)?)
        .await
        .map_err(err)?;
    let renewals = session
        .declare_queryable(keys::job_renewals(run)?)
        .await
        .map_err(err)?;
    let results = session
        .declare_queryable(keys::job_results(run)?)
        .await
        .map_err(err)?;
    // Announced only once the queryables exist, so "alive" means "answering".
    let _alive = ikq_common::announce(session, "orchestrator", &ikq_common::instance_id()).await?;
    let bar = progress(table.total(), show_progress);
    bar.set_prefix(run.to_owned());
    bar.set_position(table.done() as u64);
    tracing::info!(
        run,
        jobs = table.total(),
        done = table.done(),
        "orchestrator serving"
    );
    let mut finished_at: Option<Instant> = table.is_finished().then(Instant::now);
    let log_progress = show_progress && !std::io::IsTerminal::is_terminal(&std::io::stderr());
    let (serving_since, done_at_start) = (Instant::now(), table.done());
    let mut logged_at = serving_since;
    tokio::pin!(stop);
    let mut tick = tokio::time::interval(Duration::from_millis(200));
    loop {
        if finished_at.is_some_and(|t| t.elapsed() >= grace) {
            break;
        }
        tokio::select! {
            q = leases.recv_async() => {
                let Ok(query) = q else { break };
                let key = query.key_expr().as_str().to_owned();
                answer(&query, MAX_SMALL_BYTES, |b| on_lease(table, &key, b, Instant::now()));
            }
            q = renewals.recv_async() => {
                let Ok(query) = q else { break };
                let key = query.key_expr().as_str().to_owned();
                answer(&query, MAX_SMALL_BYTES, |b| on_renew(table, &key, b, Instant::now()));
            }
            q = results.recv_async() => {
                let Ok(query) = q else { break };
                let key = query.key_expr().as_str().to_owned();
                if let Some(e) = answer(&query, MAX_RESULT_BYTES, |b| on_result(table, journal, &key, b)) {
                    tracing::warn!(error = %e, "result refused");
                }
                let (collisions, successes) = table.outcome_counts();
                bar.set_position(table.done() as u64);
                bar.set_message(format!(
                    "collisions {collisions} successes {successes} failed {}",
                    table.failures().len()
                ));
                if table.is_finished() && finished_at.is_none() {
                    finished_at = Some(Instant::now());
                }
            }
            _ = tick.tick() => {
                if log_progress && finished_at.is_none() && logged_at.elapsed() >= PROGRESS_LOG_EVERY {
                    logged_at = Instant::now();
                    let line = progress_line(table.done(), table.total(), done_at_start, serving_since.elapsed());
                    tracing::info!(run, "{line}");
                }
            }
            () = &mut stop => {
                bar.finish_and_clear();
                return Ok(End::Interrupted);
            }
        }
    }
    bar.finish_and_clear();
    Ok(if table.is_finished() {
        End::Finished
    } else {
        End::Interrupted
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::experiment::CellKey;
    use crate::jobs::Limits;
    use ikq_proto::{EpisodeResult, JobSpec, Message};

    /// `jobs` baseline jobs `j0`, `j1`, ... of run `r`.
    fn table_of(jobs: usize, limits: Limits) -> JobTable {
        let specs = (0..jobs)
            .map(|i| {
                let cell = CellKey {
                    scenario: "s".into(),
                    mode: ikq_proto::Mode::Baseline,
                    n_points: None,
                };
                let spec = JobSpec {
                    run: "r".into(),
                    job_id: format!("j{i}"),
                    ..Default::default()
                };
                (cell, spec)
            })
            .collect();
        JobTable::new(specs, limits)
    }

    fn table() -> JobTable {
        table_of(1, Limits::new(Duration::from_secs(10)))
    }

    /// SEC-9: a request counts only as the worker its key names (the router vouches for the
    /// key's identity), and the workers of one identity share one cap of live leases.
    #[test]
    fn a_worker_asks_only_as_itself_and_an_identity_gains_nothing_by_new_ids() {
        let limits = Limits {
            max_leases_per_identity: 3,
            ..Limits::new(Duration::from_secs(10))
        };
        let mut t = table_of(10, limits);
        let now = Instant::now();
        let ask = |t: &mut JobTable, key: &str, worker: &str| {
            let req = LeaseRequest {
                worker_id: worker.into(),
            };
            on_lease(t, key, &req.encode_to_vec(), now)
        };
        let own = |w: &str| keys::job_lease("r", w).unwrap();
        // Another worker's id in the payload, a wildcard or no worker in the key: refused.
        for (key, worker) in [
            (own("mallory.a"), "alice.a"),
            (keys::job_leases("r").unwrap(), "alice.a"),
            ("ikq/v1/jobs/r/lease".to_owned(), "alice.a"),
        ] {
            let e = ask(&mut t, &key, worker).unwrap_err();
            assert_eq!(e.field, "worker_id", "{key}");
        }
        let leased = |r: LeaseReply| matches!(r.outcome, Some(lease_reply::Outcome::Lease(_)));
        // mallory rotates ids: three leases in all, whatever the ids; alice still gets hers.
        let mut got = 0;
        for i in 0..8 {
            let w = format!("mallory.{i}");
            got += usize::from(leased(ask(&mut t, &own(&w), &w).unwrap()));
        }
        assert_eq!(got, 3);
        assert!(leased(ask(&mut t, &own("alice.a"), "alice.a").unwrap()));
        let any = keys::job_lease_any("alice.b").unwrap();
        assert!(
            leased(ask(&mut t, &any, "alice.b").unwrap()),
            "the run chunk may be a wildcard"
        );
    }

    #[test]
    fn progress_line_says_counted_rate_and_time_left() {
        let line = progress_line(30, 130, 10, Duration::from_secs(60));
        assert_eq!(line, "30/130 episodes, 20.0/min, about 300 s left");
        // A resumed run counts its rate from what it found done, not from zero.
        assert!(progress_line(10, 130, 10, Duration::from_secs(60)).contains("not yet known"));
    }

    /// REL-1: an accepted result is in the journal before it is acknowledged; a refused one
    /// is not.
    #[test]
    fn results_are_journaled_before_they_are_acknowledged() {
        let dir = std::env::temp_dir().join(format!("ikq-serve-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let (mut journal, _) = Journal::open(&dir).unwrap();
        let mut t = table();
        let lease_key = keys::job_lease("r", "w").unwrap();
        let result_key = keys::job_result("r", "w").unwrap();
        let lease = LeaseRequest {
            worker_id: "w".into(),
        };
        let reply = on_lease(&mut t, &lease_key, &lease.encode_to_vec(), Instant::now()).unwrap();
        let Some(lease_reply::Outcome::Lease(l)) = reply.outcome else {
            panic!("no lease")
        };
        let forged = JobResult {
            lease_id: "guess".into(),
            job_id: "j0".into(),
            worker_id: "w".into(),
            error: "stop everything".into(),
            ..Default::default()
        };
        assert!(on_result(&mut t, &mut journal, &result_key, &forged.encode_to_vec()).is_err());
        assert!(on_result(&mut t, &mut journal, &result_key, b"\xff\xff").is_err());
        let good = JobResult {
            lease_id: l.lease_id.clone(),
            job_id: "j0".into(),
            worker_id: "w".into(),
            episode: Some(EpisodeResult {
                steps: 3,
                ..Default::default()
            }),
            error: String::new(),
            software: [("mujoco".to_owned(), "3.3.7".to_owned())].into(),
        };
        // Out of range from the holder: a failed attempt, journaled, and the job runs again;
        // so is a software list beyond its bounds.
        let mut bad = good.clone();
        if let Some(e) = bad.episode.as_mut() {
            e.min_distance_m = f64::NAN;
        }
        let mut bloated = good.clone();
        bloated.software = (0..33).map(|i| (format!("p{i}"), String::new())).collect();
        let mut l = l;
        for (mut bad, field) in [(bad, "episode.min_distance_m"), (bloated, "software")] {
            bad.lease_id = l.lease_id.clone();
            let e = on_result(&mut t, &mut journal, &result_key, &bad.encode_to_vec()).unwrap_err();
            assert_eq!(e.field, field);
            let reply =
                on_lease(&mut t, &lease_key, &lease.encode_to_vec(), Instant::now()).unwrap();
            let Some(lease_reply::Outcome::Lease(again)) = reply.outcome else {
                panic!("the job is leased again")
            };
            l = again;
        }
        let good = JobResult {
            lease_id: l.lease_id.clone(),
            ..good
        };
        assert!(
            on_result(&mut t, &mut journal, &result_key, &good.encode_to_vec())
                .unwrap()
                .accepted
        );
        // The counted worker's software is the run's provenance, also after a resume.
        assert_eq!(t.software()["w"]["mujoco"], "3.3.7");
        drop(journal);
        let (_, kept) = Journal::open(&dir).unwrap();
        assert_eq!(kept.len(), 3);
        assert!(kept[0].error.starts_with("invalid result"));
        assert!(kept[1].error.contains("software"));
        assert_eq!(kept[2], good);
        let mut resumed = table();
        for r in &kept {
            resumed.replay(r).unwrap();
        }
        assert!(resumed.is_finished());
        assert_eq!(resumed.results().len(), 1);
        assert_eq!(resumed.software(), t.software());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
