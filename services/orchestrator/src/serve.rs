//! The orchestrator's Zenoh side: lease, renew and result queryables for one run, a progress
//! bar, and the run's end (every job counted, or a job the workers could not run).

use std::time::{Duration, Instant};

use ikq_common::{payload, reply_err, reply_ok};
use ikq_proto::{
    JobResult, LeaseReply, LeaseRequest, NoJob, RenewReply, RenewRequest, keys, lease_reply,
};

use crate::jobs::{Grant, JobTable};

/// How a run ended.
#[derive(Debug)]
pub enum End {
    /// Every job has its result.
    Finished,
    /// A worker could not run a job (the message says why); the run stops.
    Failed(String),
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

/// Serve the run until it ends; keep answering `finished` to late lease requests for
/// `grace` after the last result so workers exit cleanly.
pub async fn serve(
    session: &zenoh::Session,
    run: &str,
    table: &mut JobTable,
    show_progress: bool,
    grace: Duration,
    stop: impl std::future::Future<Output = ()>,
) -> anyhow::Result<End> {
    let err = |e: zenoh::Error| anyhow::anyhow!("zenoh: {e}");
    let leases = session
        .declare_queryable(keys::job_lease(run)?)
        .await
        .map_err(err)?;
    let renewals = session
        .declare_queryable(keys::job_renew(run)?)
        .await
        .map_err(err)?;
    let results = session
        .declare_queryable(keys::job_result(run)?)
        .await
        .map_err(err)?;
    // Announced only once the queryables exist, so "alive" means "answering".
    let _alive = ikq_common::announce(session, "orchestrator", &ikq_common::instance_id()).await?;
    let bar = progress(table.total(), show_progress);
    bar.set_prefix(run.to_owned());
    bar.set_position(table.done() as u64);
    tracing::info!(run, jobs = table.total(), "orchestrator serving");
    let (mut collisions, mut successes) = (0usize, 0usize);
    let mut finished_at: Option<Instant> = table.is_finished().then(Instant::now);
    let mut end = if table.is_finished() {
        Some(End::Finished)
    } else {
        None
    };
    tokio::pin!(stop);
    let mut tick = tokio::time::interval(Duration::from_millis(200));
    loop {
        if finished_at.is_some_and(|t| t.elapsed() >= grace) {
            break;
        }
        tokio::select! {
            q = leases.recv_async() => {
                let Ok(query) = q else { break };
                let req = match ikq_proto::decode::<LeaseRequest>("LeaseRequest", &payload(&query)) {
                    Ok(r) => r,
                    Err(e) => { reply_err(&query, &e).await; continue; }
                };
                let outcome = if end.as_ref().is_some_and(|e| !matches!(e, End::Finished)) {
                    lease_reply::Outcome::NoJob(NoJob { finished: true, retry_after_s: 0.0 })
                } else {
                    match table.lease(&req.worker_id, Instant::now()) {
                        Grant::Lease(l) => {
                            tracing::debug!(worker = req.worker_id, lease = l.lease_id, "leased");
                            lease_reply::Outcome::Lease(*l)
                        }
                        Grant::Wait(d) => lease_reply::Outcome::NoJob(NoJob { finished: false, retry_after_s: d.as_secs_f64() }),
                        Grant::Finished => lease_reply::Outcome::NoJob(NoJob { finished: true, retry_after_s: 0.0 }),
                    }
                };
                reply_ok(&query, &LeaseReply { outcome: Some(outcome) }).await;
            }
            q = renewals.recv_async() => {
                let Ok(query) = q else { break };
                let result = ikq_proto::decode::<RenewRequest>("RenewRequest", &payload(&query))
                    .and_then(|r| table.renew(&r.lease_id, Instant::now()));
                match result {
                    Ok(d) => reply_ok(&query, &RenewReply { lease_s: d.as_secs_f64() }).await,
                    Err(e) => reply_err(&query, &e).await,
                }
            }
            q = results.recv_async() => {
                let Ok(query) = q else { break };
                let res = match ikq_proto::decode::<JobResult>("JobResult", &payload(&query)) {
                    Ok(r) => r,
                    Err(e) => { reply_err(&query, &e).await; continue; }
                };
                if !res.error.is_empty() {
                    tracing::error!(job = res.job_id, worker = res.worker_id, error = res.error, "a job failed");
                    reply_err(&query, &ikq_proto::Error::new(ikq_proto::ErrorCode::InvalidArgument, "error", "the run stops")).await;
                    if end.is_none() {
                        end = Some(End::Failed(format!("job {} on {}: {}", res.job_id, res.worker_id, res.error)));
                        finished_at = Some(Instant::now());
                    }
                    continue;
                }
                let collided = res.episode.as_ref().is_some_and(|e| e.collided);
                let success = res.episode.as_ref().is_some_and(|e| e.success);
                match table.complete(&res.job_id, &res.worker_id, res.episode) {
                    Ok(ack) => {
                        if ack.accepted {
                            collisions += usize::from(collided);
                            successes += usize::from(success);
                            bar.set_position(table.done() as u64);
                            bar.set_message(format!("collisions {collisions} successes {successes}"));
                            tracing::debug!(job = res.job_id, worker = res.worker_id, "result counted");
                        } else {
                            tracing::info!(job = res.job_id, worker = res.worker_id, "duplicate result ignored");
                        }
                        reply_ok(&query, &ack).await;
                        if table.is_finished() && end.is_none() {
                            end = Some(End::Finished);
                            finished_at = Some(Instant::now());
                        }
                    }
                    Err(e) => reply_err(&query, &e).await,
                }
            }
            _ = tick.tick() => {}
            () = &mut stop => {
                end.get_or_insert(End::Interrupted);
                break;
            }
        }
    }
    bar.finish_and_clear();
    Ok(end.unwrap_or(End::Interrupted))
}
