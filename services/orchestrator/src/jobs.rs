//! The job table: episode jobs handed out as leases with deadlines, results taken exactly once,
//! and only from the holder of the job's lease (SEC-9).
//!
//! - A pending job, or one whose lease expired, is leased to the next worker that asks; a
//!   worker holds at most `max_leases_per_worker` live leases and the workers of one identity
//!   (their ids' part before the first '.', which the router's access control vouches for in
//!   the key a worker asks on) at most `max_leases_per_identity` together, so rotating worker
//!   ids gains an identity nothing. Lease ids are 128 random bits.
//! - A renewal, a result or an error counts only with the job's current `lease_id` *and* the
//!   `worker_id` it was granted to; anything else is `UNKNOWN_LEASE`. A lease that expired but
//!   was not yet handed to someone else still counts (same seed, same episode).
//! - A result is range-checked against its job before it counts; a second result for a counted
//!   job from the same lease is acknowledged as a duplicate, from anyone else refused.
//! - An error from the holder fails that job's attempt: it runs again, up to `max_attempts`,
//!   then it is recorded as failed. The run goes on.
//!
//! Time is passed in, so the table is tested without clocks.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::time::{Duration, Instant};

use ikq_proto::{EpisodeResult, ErrorCode, JobSpec, Lease, ResultAck, keys};

use crate::experiment::CellKey;
use crate::result_check::{check_result, check_software, invalid};

#[derive(Debug, Clone)]
enum State {
    Pending,
    Leased {
        lease_id: String,
        worker: String,
        until: Instant,
    },
    Done {
        lease_id: String,
    },
    Failed,
}

#[derive(Debug, Clone)]
pub struct Job {
    pub cell: CellKey,
    pub spec: JobSpec,
    state: State,
    /// How many times it was leased.
    pub leases: u32,
    /// Errors reported by its lease holders, in order.
    pub errors: Vec<String>,
}

/// A counted result.
#[derive(Debug, Clone)]
pub struct Finished {
    pub cell: CellKey,
    pub job_id: String,
    pub worker: String,
    pub episode: EpisodeResult,
}

/// A job given up after `max_attempts` errors.
#[derive(Debug, Clone, PartialEq)]
pub struct Failure {
    pub job_id: String,
    /// The job's scenario (its name).
    pub scenario: String,
    pub errors: Vec<String>,
}

/// What a lease request gets.
#[derive(Debug, Clone, PartialEq)]
pub enum Grant {
    Lease(Box<Lease>),
    /// Every remaining job is leased (or this worker holds its maximum); ask again after this
    /// long.
    Wait(Duration),
    Finished,
}

/// What happened to a job's error report.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Attempt {
    /// The job runs again (attempt number, of at most `max_attempts`).
    Retry(u32),
    /// The job is given up and recorded as failed.
    GivenUp,
}

/// The table's limits.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    pub lease: Duration,
    pub max_leases_per_worker: usize,
    /// Live leases all the workers of one identity (the part of their ids before the first
    /// '.', the router's scope) may hold together: rotating worker ids gains nothing beyond it.
    pub max_leases_per_identity: usize,
    pub max_attempts: u32,
    /// Longest episode a result may report (simulator steps).
    pub max_steps: u32,
}

impl Limits {
    /// The defaults (the orchestrator config's too), with a 60 s lease.
    pub const DEFAULT: Self = Self {
        lease: Duration::from_secs(60),
        max_leases_per_worker: 2,
        max_leases_per_identity: 256,
        max_attempts: 3,
        max_steps: 100_000,
    };

    pub fn new(lease: Duration) -> Self {
        Self {
            lease,
            ..Self::DEFAULT
        }
    }
}

#[derive(Debug)]
pub struct JobTable {
    jobs: Vec<Job>,
    index: HashMap<String, usize>,
    /// The jobs (indices) now pending and now leased: a lease looks at these, not at every job
    /// (a million-job run would cost a scan of all of them per lease).
    pending: BTreeSet<usize>,
    leased: BTreeSet<usize>,
    limits: Limits,
    done: usize,
    /// Leases that expired and were handed out again.
    pub expired: u32,
    /// Results ignored because the job already had one.
    pub duplicates: u32,
    /// Renewals, results or errors refused because they did not come from the lease holder.
    pub refused: u32,
    results: Vec<Finished>,
    /// Of `results`: how many collided, how many succeeded.
    collisions: usize,
    successes: usize,
    failures: Vec<Failure>,
    /// What each worker whose results were counted runs (`JobResult.software`), latest report.
    software: BTreeMap<String, BTreeMap<String, String>>,
}

fn unknown_lease(message: String) -> ikq_proto::Error {
    ikq_proto::Error::new(ErrorCode::UnknownLease, "lease_id", message)
}

/// 128 random bits as hex: a lease id nobody can guess.
fn random_lease_id() -> String {
    let mut bytes = [0u8; 16];
    if let Err(e) = getrandom::fill(&mut bytes) {
        // No entropy source is no way to run a service that hands out capabilities.
        panic!("no random source for lease ids: {e}");
    }
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

impl JobTable {
    pub fn new(jobs: Vec<(CellKey, JobSpec)>, limits: Limits) -> Self {
        let index = jobs
            .iter()
            .enumerate()
            .map(|(i, (_, s))| (s.job_id.clone(), i))
            .collect();
        let pending = (0..jobs.len()).collect();
        Self {
            pending,
            leased: BTreeSet::new(),
            jobs: jobs
                .into_iter()
                .map(|(cell, spec)| Job {
                    cell,
                    spec,
                    state: State::Pending,
                    leases: 0,
                    errors: Vec::new(),
                })
                .collect(),
            index,
            limits,
            done: 0,
            expired: 0,
            duplicates: 0,
            refused: 0,
            results: Vec::new(),
            collisions: 0,
            successes: 0,
            failures: Vec::new(),
            software: BTreeMap::new(),
        }
    }

    pub fn total(&self) -> usize {
        self.jobs.len()
    }

    /// Jobs with a result or given up.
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

    /// Counted results that collided, and that succeeded (for the progress line; kept as the
    /// results come, not summed over them each time).
    pub fn outcome_counts(&self) -> (usize, usize) {
        (self.collisions, self.successes)
    }

    /// Jobs given up after their errors.
    pub fn failures(&self) -> &[Failure] {
        &self.failures
    }

    /// Job `i` takes `state`; the pending and leased sets follow.
    fn set_state(&mut self, i: usize, state: State) {
        self.pending.remove(&i);
        self.leased.remove(&i);
        match state {
            State::Pending => {
                self.pending.insert(i);
            }
            State::Leased { .. } => {
                self.leased.insert(i);
            }
            State::Done { .. } | State::Failed => {}
        }
        self.jobs[i].state = state;
    }

    /// Job `i`'s lease: its holder and its end (None unless leased).
    fn lease_of(&self, i: usize) -> Option<(&str, Instant)> {
        match &self.jobs[i].state {
            State::Leased { worker, until, .. } => Some((worker, *until)),
            _ => None,
        }
    }

    /// Live leases held by the workers `holds` picks out (by their ids).
    fn live_leases(&self, holds: impl Fn(&str) -> bool, now: Instant) -> usize {
        self.leased
            .iter()
            .filter_map(|&i| self.lease_of(i))
            .filter(|&(w, until)| holds(w) && until > now)
            .count()
    }

    /// Lease the first job that is pending or whose lease expired.
    pub fn lease(&mut self, worker: &str, now: Instant) -> Grant {
        if self.is_finished() {
            return Grant::Finished;
        }
        let identity = keys::identity_of(worker);
        if self.live_leases(|w| w == worker, now) >= self.limits.max_leases_per_worker
            || self.live_leases(|w| keys::identity_of(w) == identity, now)
                >= self.limits.max_leases_per_identity
        {
            return Grant::Wait(Duration::from_secs(1));
        }
        // The first job, in the run's order, that is pending or whose lease expired.
        let expired = self
            .leased
            .iter()
            .copied()
            .find(|&i| self.lease_of(i).is_some_and(|(_, until)| until <= now));
        let pick = match (self.pending.first().copied(), expired) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        let Some(i) = pick else {
            let soonest = self
                .leased
                .iter()
                .filter_map(|&i| self.lease_of(i))
                .map(|(_, u)| u)
                .min();
            let wait = soonest
                .map(|s| s.saturating_duration_since(now))
                .unwrap_or(Duration::from_secs(1));
            return Grant::Wait(wait.clamp(Duration::from_millis(50), Duration::from_secs(1)));
        };
        if let State::Leased {
            lease_id, worker, ..
        } = &self.jobs[i].state
        {
            tracing::warn!(
                job = self.jobs[i].spec.job_id,
                lease_id,
                worker,
                "lease expired: job runs again"
            );
            self.expired += 1;
        }
        let lease_id = random_lease_id();
        self.set_state(
            i,
            State::Leased {
                lease_id: lease_id.clone(),
                worker: worker.to_owned(),
                until: now + self.limits.lease,
            },
        );
        let job = &mut self.jobs[i];
        job.leases += 1;
        Grant::Lease(Box::new(Lease {
            lease_id,
            job: Some(job.spec.clone()),
            lease_s: self.limits.lease.as_secs_f64(),
        }))
    }

    /// The job `job_id` if `lease_id` and `worker` are its current lease holder's.
    fn held(
        &mut self,
        job_id: &str,
        lease_id: &str,
        worker: &str,
    ) -> Result<usize, ikq_proto::Error> {
        let i = *self
            .index
            .get(job_id)
            .ok_or_else(|| invalid("job_id", format!("no job {job_id:?} in this run")))?;
        match &self.jobs[i].state {
            State::Leased {
                lease_id: l,
                worker: w,
                ..
            } if l == lease_id && w == worker => Ok(i),
            _ => {
                self.refused += 1;
                Err(unknown_lease(format!(
                    "job {job_id:?} is not leased to {worker:?} under this lease id (finished, expired and handed out again, or never granted)"
                )))
            }
        }
    }

    /// Extend a lease that is still this worker's.
    pub fn renew(
        &mut self,
        lease_id: &str,
        worker: &str,
        now: Instant,
    ) -> Result<Duration, ikq_proto::Error> {
        let found = self.jobs.iter().position(|j| {
            matches!(&j.state, State::Leased { lease_id: l, worker: w, .. } if l == lease_id && w == worker)
        });
        let Some(i) = found else {
            self.refused += 1;
            return Err(unknown_lease(format!(
                "lease {lease_id:?} is not held by {worker:?} (finished, expired and handed to another worker, or never granted)"
            )));
        };
        if let State::Leased { until, .. } = &mut self.jobs[i].state {
            *until = now + self.limits.lease;
        }
        Ok(self.limits.lease)
    }

    /// Take a result from the job's lease holder: counted if the job has none yet.
    pub fn complete(
        &mut self,
        lease_id: &str,
        job_id: &str,
        worker: &str,
        episode: Option<EpisodeResult>,
    ) -> Result<ResultAck, ikq_proto::Error> {
        self.complete_then(lease_id, job_id, worker, episode, || Ok(()))
    }

    /// [`JobTable::complete`], with `record` (the journal's append) run once the result is
    /// known to count and before the table counts it: if it fails, nothing changes, so a
    /// result is never counted, nor later acknowledged as a duplicate, without its record.
    pub fn complete_then(
        &mut self,
        lease_id: &str,
        job_id: &str,
        worker: &str,
        episode: Option<EpisodeResult>,
        record: impl FnOnce() -> Result<(), ikq_proto::Error>,
    ) -> Result<ResultAck, ikq_proto::Error> {
        if let Some(&i) = self.index.get(job_id)
            && let State::Done { lease_id: l } = &self.jobs[i].state
        {
            if l == lease_id {
                self.duplicates += 1;
                return Ok(ResultAck {
                    accepted: false,
                    duplicate: true,
                });
            }
            self.refused += 1;
            return Err(unknown_lease(format!(
                "job {job_id:?} was counted from another lease"
            )));
        }
        let i = self.held(job_id, lease_id, worker)?;
        let Some(episode) = episode else {
            return Err(invalid("episode", "a result needs its episode".into()));
        };
        check_result(&self.jobs[i].spec, &episode, self.limits.max_steps)?;
        record()?;
        self.set_state(
            i,
            State::Done {
                lease_id: lease_id.to_owned(),
            },
        );
        let job = &self.jobs[i];
        self.done += 1;
        self.collisions += usize::from(episode.collided);
        self.successes += usize::from(episode.success);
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

    /// Why the current holder's result for its job cannot count (a missing episode, another
    /// episode, a number out of range); `Ok` when it can, or when `res` is not from the job's
    /// holder at all (then [`JobTable::complete`] refuses it).
    pub fn holder_result_problem(
        &self,
        res: &ikq_proto::JobResult,
    ) -> Result<(), ikq_proto::Error> {
        let Some(&i) = self.index.get(&res.job_id) else {
            return Ok(());
        };
        let job = &self.jobs[i];
        let holder = matches!(&job.state, State::Leased { lease_id, worker, .. } if *lease_id == res.lease_id && *worker == res.worker_id);
        if !holder {
            return Ok(());
        }
        check_software(&res.software)?;
        match &res.episode {
            Some(e) => check_result(&job.spec, e, self.limits.max_steps),
            None => Err(invalid("episode", "a result needs its episode".into())),
        }
    }

    /// Count `res` ([`JobTable::complete`]) and, when it is counted, remember what its worker
    /// runs for the run's provenance.
    pub fn complete_result(
        &mut self,
        res: &ikq_proto::JobResult,
        record: impl FnOnce() -> Result<(), ikq_proto::Error>,
    ) -> Result<ResultAck, ikq_proto::Error> {
        check_software(&res.software)?;
        let ack = self.complete_then(
            &res.lease_id,
            &res.job_id,
            &res.worker_id,
            res.episode.clone(),
            record,
        )?;
        if ack.accepted {
            let software = res.software.iter().map(|(k, v)| (k.clone(), v.clone()));
            self.software
                .insert(res.worker_id.clone(), software.collect());
        }
        Ok(ack)
    }

    /// What each worker whose results were counted reported it runs.
    pub fn software(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        &self.software
    }

    /// The lease holder could not run the job: it runs again, or is given up.
    pub fn fail(
        &mut self,
        lease_id: &str,
        job_id: &str,
        worker: &str,
        error: &str,
    ) -> Result<Attempt, ikq_proto::Error> {
        self.fail_then(lease_id, job_id, worker, error, || Ok(()))
    }

    /// [`JobTable::fail`], with `record` run once the error is the holder's and before the
    /// table counts the attempt (nothing changes if it fails).
    pub fn fail_then(
        &mut self,
        lease_id: &str,
        job_id: &str,
        worker: &str,
        error: &str,
        record: impl FnOnce() -> Result<(), ikq_proto::Error>,
    ) -> Result<Attempt, ikq_proto::Error> {
        let i = self.held(job_id, lease_id, worker)?;
        record()?;
        let max = self.limits.max_attempts;
        let job = &mut self.jobs[i];
        job.errors.push(error.chars().take(2000).collect());
        let attempts = job.errors.len() as u32;
        if attempts >= max {
            self.set_state(i, State::Failed);
            let job = &self.jobs[i];
            self.done += 1;
            self.failures.push(Failure {
                job_id: job_id.to_owned(),
                scenario: job.cell.scenario.clone(),
                errors: job.errors.clone(),
            });
            Ok(Attempt::GivenUp)
        } else {
            self.set_state(i, State::Pending);
            Ok(Attempt::Retry(attempts + 1))
        }
    }

    /// Replay a journaled result or error (`--resume`): the job's lease is taken as held by
    /// the recorded worker under the recorded lease id.
    pub fn replay(&mut self, r: &ikq_proto::JobResult) -> Result<(), ikq_proto::Error> {
        let Some(&i) = self.index.get(&r.job_id) else {
            return Err(invalid(
                "job_id",
                format!("no job {:?} in this run", r.job_id),
            ));
        };
        if matches!(self.jobs[i].state, State::Done { .. } | State::Failed) {
            return Ok(());
        }
        self.set_state(
            i,
            State::Leased {
                lease_id: r.lease_id.clone(),
                worker: r.worker_id.clone(),
                until: Instant::now(),
            },
        );
        if r.error.is_empty() {
            self.complete_result(r, || Ok(())).map(|_| ())
        } else {
            self.fail(&r.lease_id, &r.job_id, &r.worker_id, &r.error)
                .map(|_| ())
        }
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
            mode: ikq_proto::Mode::Baseline,
            n_points: None,
        };
        let jobs = (0..n)
            .map(|i| {
                (
                    cell.clone(),
                    JobSpec {
                        run: "r".into(),
                        job_id: format!("j{i}"),
                        mode: ikq_proto::Mode::Baseline as i32,
                        episode: i,
                        seed: u64::from(i),
                        ..Default::default()
                    },
                )
            })
            .collect();
        JobTable::new(jobs, Limits::new(Duration::from_secs(lease_s)))
    }

    fn result_for(l: &Lease) -> EpisodeResult {
        let spec = l.job.as_ref().unwrap();
        EpisodeResult {
            episode: spec.episode,
            seed: spec.seed,
            steps: 10,
            min_distance_m: 0.05,
            ..Default::default()
        }
    }

    fn leased(g: Grant) -> Lease {
        match g {
            Grant::Lease(l) => *l,
            other => panic!("expected a lease, got {other:?}"),
        }
    }

    fn job_of(l: &Lease) -> String {
        l.job.as_ref().unwrap().job_id.clone()
    }

    #[test]
    fn an_expired_lease_is_re_run_and_only_the_current_holder_counts() {
        let t0 = Instant::now();
        let mut t = table(1, 10);
        let a = leased(t.lease("a", t0));
        assert!(matches!(t.lease("b", t0), Grant::Wait(_)));
        let b = leased(t.lease("b", t0 + Duration::from_secs(11)));
        assert_eq!(t.expired, 1);
        assert!(
            t.renew(&a.lease_id, "a", t0 + Duration::from_secs(11))
                .is_err()
        );
        let job = job_of(&a);
        let late = t.complete(&a.lease_id, &job, "a", Some(result_for(&a)));
        assert_eq!(late.unwrap_err().code, ErrorCode::UnknownLease as i32);
        assert!(
            t.complete(&b.lease_id, &job, "b", Some(result_for(&b)))
                .unwrap()
                .accepted
        );
        let again = t
            .complete(&b.lease_id, &job, "b", Some(result_for(&b)))
            .unwrap();
        assert!(again.duplicate, "the holder's retry is a duplicate");
        assert!(
            t.complete(&a.lease_id, &job, "a", Some(result_for(&a)))
                .is_err()
        );
        assert_eq!((t.done(), t.results().len(), t.duplicates), (1, 1, 1));
        assert_eq!(t.lease("c", t0), Grant::Finished);
    }

    #[test]
    fn renewing_keeps_the_lease_only_for_its_worker() {
        let t0 = Instant::now();
        let mut t = table(1, 10);
        let a = leased(t.lease("a", t0));
        assert!(t.renew(&a.lease_id, "mallory", t0).is_err());
        t.renew(&a.lease_id, "a", t0 + Duration::from_secs(8))
            .unwrap();
        assert!(matches!(
            t.lease("b", t0 + Duration::from_secs(15)),
            Grant::Wait(_)
        ));
    }

    /// SEC-9: results for jobs never leased, under guessed or foreign lease ids, or from
    /// another worker are refused; so are results out of range.
    #[test]
    fn forged_foreign_and_out_of_range_results_are_refused() {
        let t0 = Instant::now();
        let mut t = table(2, 10);
        let forged = EpisodeResult {
            episode: 1,
            seed: 1,
            steps: 5,
            ..Default::default()
        };
        assert!(
            t.complete("r-1", "j1", "mallory", Some(forged.clone()))
                .is_err(),
            "never leased"
        );
        let a = leased(t.lease("a", t0));
        assert_eq!(a.lease_id.len(), 32, "128 random bits");
        let b = leased(t.lease("b", t0));
        assert_ne!(a.lease_id, b.lease_id);
        let ja = job_of(&a);
        assert!(
            t.complete(&a.lease_id, &ja, "mallory", Some(result_for(&a)))
                .is_err(),
            "other worker"
        );
        assert!(
            t.complete(&b.lease_id, &ja, "b", Some(result_for(&a)))
                .is_err(),
            "other lease"
        );
        assert!(
            t.complete(&a.lease_id, "nope", "a", Some(result_for(&a)))
                .is_err()
        );
        assert!(t.complete(&a.lease_id, &ja, "a", None).is_err());
        let mut wrong = result_for(&b);
        assert!(
            t.complete(&a.lease_id, &ja, "a", Some(wrong.clone()))
                .is_err(),
            "other episode"
        );
        for bad in [
            EpisodeResult {
                min_distance_m: f64::NAN,
                ..result_for(&a)
            },
            EpisodeResult {
                uncorrected_steps: 999,
                ..result_for(&a)
            },
            EpisodeResult {
                steps: 0,
                ..result_for(&a)
            },
            EpisodeResult {
                corrector_latency_ms: vec![1.0; 3],
                corrector_calls: 2,
                ..result_for(&a)
            },
            EpisodeResult {
                wall_s: f64::INFINITY,
                ..result_for(&a)
            },
            EpisodeResult {
                first_contact: "x".repeat(300),
                ..result_for(&a)
            },
            EpisodeResult {
                collided: true,
                first_contact_time_s: f64::NAN,
                ..result_for(&a)
            },
            // Contradictions: a penetration without a contact, a contact without a name, a
            // baseline episode that asked the corrector, success at the end but at no step.
            EpisodeResult {
                success: true,
                success_any_step: false,
                ..result_for(&a)
            },
            EpisodeResult {
                min_distance_m: -0.01,
                ..result_for(&a)
            },
            EpisodeResult {
                collided: true,
                first_contact_time_s: 1.0,
                ..result_for(&a)
            },
            EpisodeResult {
                corrector_calls: 3,
                ..result_for(&a)
            },
            // Detours: in a baseline episode, more completed than started, a time that is none.
            EpisodeResult {
                detours_started: 1,
                ..result_for(&a)
            },
            EpisodeResult {
                detours_completed: 1,
                ..result_for(&a)
            },
            EpisodeResult {
                detour_decision_ms: vec![f32::NAN],
                ..result_for(&a)
            },
        ] {
            let e = t.complete(&a.lease_id, &ja, "a", Some(bad)).unwrap_err();
            assert_eq!(e.code, ErrorCode::InvalidArgument as i32, "{e}");
        }
        // NaN is "no contact" for an episode without one.
        wrong = EpisodeResult {
            first_contact_time_s: f64::NAN,
            ..result_for(&a)
        };
        assert!(
            t.complete(&a.lease_id, &ja, "a", Some(wrong))
                .unwrap()
                .accepted
        );
        assert_eq!(t.done(), 1);
        assert!(t.refused >= 3);
    }

    /// REL-3: a result whose record cannot be written (a full disk) is refused and changes
    /// nothing: the job is still the worker's, and its retry counts (not as a duplicate).
    /// Likewise an error.
    #[test]
    fn nothing_counts_before_its_record_is_written() {
        let t0 = Instant::now();
        let mut t = table(2, 10);
        let full = || {
            Err(ikq_proto::Error::new(
                ErrorCode::Unavailable,
                "",
                "no space left on device",
            ))
        };
        let a = leased(t.lease("a", t0));
        let job = job_of(&a);
        let e = t
            .complete_then(&a.lease_id, &job, "a", Some(result_for(&a)), full)
            .unwrap_err();
        assert_eq!(e.code, ErrorCode::Unavailable as i32);
        assert_eq!((t.done(), t.results().len()), (0, 0));
        let ack = t
            .complete(&a.lease_id, &job, "a", Some(result_for(&a)))
            .unwrap();
        assert!(ack.accepted && !ack.duplicate);
        let b = leased(t.lease("b", t0));
        assert!(
            t.fail_then(&b.lease_id, &job_of(&b), "b", "boom", full)
                .is_err()
        );
        assert!(
            t.complete(&b.lease_id, &job_of(&b), "b", Some(result_for(&b)))
                .unwrap()
                .accepted,
            "the failed record changed nothing: the job is still b's"
        );
        assert!(t.is_finished());
        let summed = t.results().iter().fold((0, 0), |(c, s), r| {
            (
                c + usize::from(r.episode.collided),
                s + usize::from(r.episode.success),
            )
        });
        assert_eq!(t.outcome_counts(), summed);
    }

    #[test]
    fn a_worker_holds_at_most_its_share_of_leases() {
        let t0 = Instant::now();
        let mut t = table(5, 10);
        leased(t.lease("greedy", t0));
        leased(t.lease("greedy", t0));
        assert!(matches!(t.lease("greedy", t0), Grant::Wait(_)));
        leased(t.lease("other", t0));
    }

    /// An error fails that job's attempt, never the run; the job is given up after its
    /// attempts, and errors from anyone but the holder are refused.
    #[test]
    fn errors_retry_the_job_then_record_it_failed() {
        let t0 = Instant::now();
        let mut t = table(2, 10);
        assert!(
            t.fail("x", "j0", "mallory", "boom").is_err(),
            "not the holder"
        );
        for attempt in 1..=3 {
            let l = leased(t.lease("a", t0));
            assert_eq!(job_of(&l), "j0");
            let got = t
                .fail(&l.lease_id, "j0", "a", "the scenario is invalid")
                .unwrap();
            if attempt < 3 {
                assert_eq!(got, Attempt::Retry(attempt + 1));
            } else {
                assert_eq!(got, Attempt::GivenUp);
            }
        }
        assert_eq!(t.failures().len(), 1);
        let l = leased(t.lease("a", t0));
        assert_eq!(job_of(&l), "j1", "the run goes on");
        t.complete(&l.lease_id, "j1", "a", Some(result_for(&l)))
            .unwrap();
        assert!(t.is_finished());
        assert_eq!(t.results().len(), 1);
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
            let mut held: Vec<(String, Lease)> = Vec::new();
            for (op, worker, dt) in ops {
                now += Duration::from_secs(dt);
                let w = format!("w{worker}");
                match op {
                    0 => if let Grant::Lease(l) = t.lease(&w, now) { held.push((w, *l)) },
                    1 => if let Some((w, l)) = held.pop() {
                        let _ = t.complete(&l.lease_id, &job_of(&l), &w, Some(result_for(&l)));
                    },
                    2 => { held.pop(); } // a worker dies
                    _ => if let Some((w, l)) = held.last() { let _ = t.renew(&l.lease_id, w, now); },
                }
            }
            // Drain: workers that never die finish everything.
            for _ in 0..100 {
                now += Duration::from_secs(11);
                match t.lease("final", now) {
                    Grant::Lease(l) => { t.complete(&l.lease_id, &job_of(&l), "final", Some(result_for(&l))).unwrap(); }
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
