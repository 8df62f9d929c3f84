//! The job table: episode jobs handed out as leases with deadlines, results taken exactly once.
//!
//! - A pending job, or one whose lease expired, is leased to the next worker that asks.
//! - A renewal extends a live lease; a lease that was re-granted to another worker cannot be
//!   renewed (`UNKNOWN_LEASE`).
//! - The first result for a job counts, whoever sends it (a late result from an expired lease
//!   is as valid as the re-run's: same seed, same episode); every later one is a duplicate.
//!
//! Time is passed in, so the table is tested without clocks.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use ikq_proto::{EpisodeResult, ErrorCode, JobSpec, Lease, ResultAck};

use crate::experiment::CellKey;

#[derive(Debug, Clone)]
enum State {
    Pending,
    Leased {
        lease_id: String,
        worker: String,
        until: Instant,
    },
    Done,
}

#[derive(Debug, Clone)]
pub struct Job {
    pub cell: CellKey,
    pub spec: JobSpec,
    state: State,
    /// How many times it was leased.
    pub leases: u32,
}

/// A counted result.
#[derive(Debug, Clone)]
pub struct Finished {
    pub cell: CellKey,
    pub job_id: String,
    pub worker: String,
    pub episode: EpisodeResult,
}

/// What a lease request gets.
#[derive(Debug, Clone, PartialEq)]
pub enum Grant {
    Lease(Box<Lease>),
    /// Every remaining job is leased; ask again after this long.
    Wait(Duration),
    Finished,
}

#[derive(Debug)]
pub struct JobTable {
    jobs: Vec<Job>,
    index: HashMap<String, usize>,
    lease: Duration,
    next_lease: u64,
    done: usize,
    /// Leases that expired and were handed out again.
    pub expired: u32,
    /// Results ignored because the job already had one.
    pub duplicates: u32,
    results: Vec<Finished>,
}

fn unknown_lease(message: String) -> ikq_proto::Error {
    ikq_proto::Error::new(ErrorCode::UnknownLease, "lease_id", message)
}

impl JobTable {
    pub fn new(jobs: Vec<(CellKey, JobSpec)>, lease: Duration) -> Self {
        let index = jobs
            .iter()
            .enumerate()
            .map(|(i, (_, s))| (s.job_id.clone(), i))
            .collect();
        Self {
            jobs: jobs
                .into_iter()
                .map(|(cell, spec)| Job {
                    cell,
                    spec,
                    state: State::Pending,
                    leases: 0,
                })
                .collect(),
            index,
            lease,
            next_lease: 0,
            done: 0,
            expired: 0,
            duplicates: 0,
            results: Vec::new(),
        }
    }

    pub fn total(&self) -> usize {
        self.jobs.len()
    }

    pub fn done(&self) -> usize {
        self.done
    }

    pub fn is_finished(&self) -> bool {
        self.done == self.jobs.len()
    }

    /// Counted results, in the order they arrived.
    pub fn results(&self) -> &[Finished] {
        &self.results
    }

    /// Lease the first job that is pending or whose lease expired.
    pub fn lease(&mut self, worker: &str, now: Instant) -> Grant {
        if self.is_finished() {
            return Grant::Finished;
        }
        let mut soonest: Option<Instant> = None;
        let pick = self.jobs.iter().position(|j| match &j.state {
            State::Pending => true,
            State::Leased { until, .. } => {
                soonest = Some(soonest.map_or(*until, |s| s.min(*until)));
                *until <= now
            }
            State::Done => false,
        });
        let Some(i) = pick else {
            let wait = soonest
                .map(|s| s.saturating_duration_since(now))
                .unwrap_or(Duration::from_secs(1));
            return Grant::Wait(wait.clamp(Duration::from_millis(50), Duration::from_secs(1)));
        };
        let job = &mut self.jobs[i];
        if let State::Leased {
            lease_id, worker, ..
        } = &job.state
        {
            tracing::warn!(
                job = job.spec.job_id,
                lease_id,
                worker,
                "lease expired: job runs again"
            );
            self.expired += 1;
        }
        self.next_lease += 1;
        let lease_id = format!("{}-{}", job.spec.run, self.next_lease);
        job.state = State::Leased {
            lease_id: lease_id.clone(),
            worker: worker.to_owned(),
            until: now + self.lease,
        };
        job.leases += 1;
        Grant::Lease(Box::new(Lease {
            lease_id,
            job: Some(job.spec.clone()),
            lease_s: self.lease.as_secs_f64(),
        }))
    }

    fn find_lease(&self, lease_id: &str) -> Option<usize> {
        self.jobs
            .iter()
            .position(|j| matches!(&j.state, State::Leased { lease_id: l, .. } if l == lease_id))
    }

    /// Extend a lease that is still this worker's.
    pub fn renew(&mut self, lease_id: &str, now: Instant) -> Result<Duration, ikq_proto::Error> {
        let Some(i) = self.find_lease(lease_id) else {
            return Err(unknown_lease(format!(
                "lease {lease_id:?} is not held (finished, or expired and handed to another worker)"
            )));
        };
        if let State::Leased { until, .. } = &mut self.jobs[i].state {
            *until = now + self.lease;
        }
        Ok(self.lease)
    }

    /// Take a result: counted if the job has none yet, else a duplicate.
    pub fn complete(
        &mut self,
        job_id: &str,
        worker: &str,
        episode: Option<EpisodeResult>,
    ) -> Result<ResultAck, ikq_proto::Error> {
        let Some(&i) = self.index.get(job_id) else {
            return Err(ikq_proto::Error::new(
                ErrorCode::InvalidArgument,
                "job_id",
                format!("no job {job_id:?} in this run"),
            ));
        };
        let job = &mut self.jobs[i];
        if matches!(job.state, State::Done) {
            self.duplicates += 1;
            return Ok(ResultAck {
                accepted: false,
                duplicate: true,
            });
        }
        let Some(episode) = episode else {
            return Err(ikq_proto::Error::new(
                ErrorCode::InvalidArgument,
                "episode",
                "a result needs its episode",
            ));
        };
        if episode.episode != job.spec.episode || episode.seed != job.spec.seed {
            return Err(ikq_proto::Error::new(
                ErrorCode::InvalidArgument,
                "episode",
                format!(
                    "job {job_id:?} is episode {} seed {}, the result says episode {} seed {}",
                    job.spec.episode, job.spec.seed, episode.episode, episode.seed
                ),
            ));
        }
        job.state = State::Done;
        self.done += 1;
        self.results.push(Finished {
            cell: job.cell.clone(),
            job_id: job_id.to_owned(),
            worker: worker.to_owned(),
            episode,
        });
        Ok(ResultAck {
            accepted: true,
            duplicate: false,
        })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn table(n: u32, lease_s: u64) -> JobTable {
        let cell = CellKey {
            scenario: "s".into(),
            mode: "baseline".into(),
            n_points: None,
        };
        let jobs = (0..n)
            .map(|i| {
                (
                    cell.clone(),
                    JobSpec {
                        run: "r".into(),
                        job_id: format!("j{i}"),
                        episode: i,
                        seed: u64::from(i),
                        ..Default::default()
                    },
                )
            })
            .collect();
        JobTable::new(jobs, Duration::from_secs(lease_s))
    }

    fn result_for(l: &Lease) -> EpisodeResult {
        let spec = l.job.as_ref().unwrap();
        EpisodeResult {
            episode: spec.episode,
            seed: spec.seed,
            ..Default::default()
        }
    }

    fn leased(g: Grant) -> Lease {
        match g {
            Grant::Lease(l) => *l,
            other => panic!("expected a lease, got {other:?}"),
        }
    }

    #[test]
    fn an_expired_lease_is_re_run_and_the_late_result_counts_once() {
        let t0 = Instant::now();
        let mut t = table(1, 10);
        let a = leased(t.lease("a", t0));
        assert!(matches!(t.lease("b", t0), Grant::Wait(_)));
        let b = leased(t.lease("b", t0 + Duration::from_secs(11)));
        assert_eq!(t.expired, 1);
        assert!(t.renew(&a.lease_id, t0 + Duration::from_secs(11)).is_err());
        let job = &a.job.as_ref().unwrap().job_id;
        assert!(t.complete(job, "a", Some(result_for(&a))).unwrap().accepted);
        assert!(
            t.complete(job, "b", Some(result_for(&b)))
                .unwrap()
                .duplicate
        );
        assert_eq!((t.done(), t.results().len(), t.duplicates), (1, 1, 1));
        assert_eq!(t.lease("c", t0), Grant::Finished);
    }

    #[test]
    fn renewing_keeps_the_lease() {
        let t0 = Instant::now();
        let mut t = table(1, 10);
        let a = leased(t.lease("a", t0));
        t.renew(&a.lease_id, t0 + Duration::from_secs(8)).unwrap();
        assert!(matches!(
            t.lease("b", t0 + Duration::from_secs(15)),
            Grant::Wait(_)
        ));
    }

    #[test]
    fn results_for_unknown_jobs_or_other_episodes_are_refused() {
        let mut t = table(2, 10);
        assert!(
            t.complete("nope", "a", Some(EpisodeResult::default()))
                .is_err()
        );
        let wrong = EpisodeResult {
            episode: 1,
            seed: 1,
            ..Default::default()
        };
        assert!(t.complete("j0", "a", Some(wrong)).is_err());
        assert!(t.complete("j0", "a", None).is_err());
        assert_eq!(t.done(), 0);
    }

    proptest! {
        /// Whatever the interleaving of leases, expiries, crashes and duplicate results, every
        /// job is counted exactly once when the table says it is finished.
        #[test]
        fn every_job_is_counted_exactly_once(
            ops in proptest::collection::vec((0u8..4, 0u8..3, 0u64..30), 1..300)
        ) {
            let mut t = table(5, 10);
            let mut now = Instant::now();
            let mut held: Vec<Lease> = Vec::new();
            for (op, worker, dt) in ops {
                now += Duration::from_secs(dt);
                match op {
                    0 => if let Grant::Lease(l) = t.lease(&format!("w{worker}"), now) { held.push(*l) },
                    1 => if let Some(l) = held.pop() {
                        let _ = t.complete(&l.job.as_ref().unwrap().job_id, "w", Some(result_for(&l)));
                    },
                    2 => { held.pop(); } // a worker dies
                    _ => if let Some(l) = held.last() { let _ = t.renew(&l.lease_id, now); },
                }
            }
            // Drain: workers that never die finish everything.
            for _ in 0..100 {
                now += Duration::from_secs(11);
                match t.lease("final", now) {
                    Grant::Lease(l) => { t.complete(&l.job.as_ref().unwrap().job_id, "final", Some(result_for(&l))).unwrap(); }
                    Grant::Finished => break,
                    Grant::Wait(_) => {}
                }
            }
            prop_assert!(t.is_finished());
            let mut ids: Vec<_> = t.results().iter().map(|r| r.job_id.clone()).collect();
            ids.sort();
            ids.dedup();
            prop_assert_eq!(ids.len(), 5);
            prop_assert_eq!(t.results().len(), 5);
        }
    }
}
