//! Solves off the async runtime: a fixed set of solver threads behind a bounded queue.
//!
//! - A request waits at most until its deadline: one still queued then is answered
//!   `UNAVAILABLE` without being solved, one being solved is stopped between steps.
//! - A full queue answers `UNAVAILABLE` at once (the worker holds and asks again).
//! - Heavy requests (more work units than `heavy_units`) never take the first thread: it
//!   solves only light ones, so a few expensive requests cannot starve ordinary corrections.
//! - A panic inside a solve is caught and answered `INTERNAL`; the thread goes on.
//! - [`Health`] says whether solves still finish: the service drops its liveliness token when
//!   requests wait and none finished for the watchdog's time.

use std::collections::VecDeque;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use ikinqp::{Correction, Corrector, Request};
use ikq_proto::ErrorCode;

use crate::lock;

/// A finished solve: the correction and how long it took (µs).
pub type Solved = Result<(Correction, f64), ikq_proto::Error>;

/// What is done with a finished solve, on the solver thread that finished it (reply to the
/// query, or hand it to an async asker).
pub type Done = Box<dyn FnOnce(Solved) + Send>;

struct Job {
    /// The solve of the request by its robot's corrector (whatever its joint count):
    /// [`solve_before`] with the job's deadline.
    solve: Box<dyn FnOnce(Instant) -> Solved + Send>,
    deadline: Instant,
    done: Done,
}

/// Whether solves still finish.
#[derive(Debug)]
pub struct Health {
    /// Requests queued or being solved.
    pending: AtomicUsize,
    /// When a solve last finished, or the queue last went from empty to busy.
    last_progress: Mutex<Instant>,
}

impl Health {
    fn new(now: Instant) -> Self {
        Self {
            pending: AtomicUsize::new(0),
            last_progress: Mutex::new(now),
        }
    }

    /// Requests are waiting and nothing finished for `watchdog`.
    pub fn stalled(&self, now: Instant, watchdog: Duration) -> bool {
        self.pending.load(Ordering::SeqCst) > 0
            && now.saturating_duration_since(*lock(&self.last_progress)) > watchdog
    }

    pub fn pending(&self) -> usize {
        self.pending.load(Ordering::SeqCst)
    }

    fn started(&self, now: Instant) {
        if self.pending.fetch_add(1, Ordering::SeqCst) == 0 {
            *lock(&self.last_progress) = now;
        }
    }

    fn finished(&self, now: Instant) {
        *lock(&self.last_progress) = now;
        self.pending.fetch_sub(1, Ordering::SeqCst);
    }
}

fn unavailable(message: impl Into<String>) -> ikq_proto::Error {
    ikq_proto::Error::new(ErrorCode::Unavailable, "", message)
}

/// A library error as the typed reply error.
pub fn from_lib(e: ikinqp::Error) -> ikq_proto::Error {
    match e {
        ikinqp::Error::Invalid { field, reason } => {
            ikq_proto::Error::new(ErrorCode::InvalidArgument, field, reason)
        }
        e @ ikinqp::Error::Deadline { .. } => unavailable(e.to_string()),
        other => ikq_proto::Error::new(ErrorCode::Internal, "", other.to_string()),
    }
}

/// Run `f`, turning a panic into an `INTERNAL` error (SAFE-7: nothing takes the service down).
pub fn guarded<T>(f: impl FnOnce() -> Result<T, ikq_proto::Error>) -> Result<T, ikq_proto::Error> {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|panic| {
        let what = panic
            .downcast_ref::<&str>()
            .map(|s| (*s).to_owned())
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_default();
        tracing::error!(panic = what, "a solve panicked");
        Err(ikq_proto::Error::new(
            ErrorCode::Internal,
            "",
            format!("the corrector failed on this request: {what}"),
        ))
    })
}

/// Solve one request before `deadline` (the plain function behind every solver thread).
pub fn solve_before<const N: usize>(
    corrector: &Corrector<N>,
    request: &Request<N>,
    deadline: Instant,
) -> Solved {
    if Instant::now() >= deadline {
        return Err(unavailable(
            "the request's deadline passed while it was queued; the corrector is busy",
        ));
    }
    guarded(|| {
        let t0 = Instant::now();
        let c = corrector
            .correct_until(request, &|| Instant::now() < deadline)
            .map_err(from_lib)?;
        Ok((c, t0.elapsed().as_secs_f64() * 1e6))
    })
}

/// Light and heavy jobs waiting for a thread.
#[derive(Default)]
struct Queues {
    light: VecDeque<Job>,
    heavy: VecDeque<Job>,
    stopped: bool,
}

struct Shared {
    queues: Mutex<Queues>,
    ready: Condvar,
    capacity: usize,
}

impl Shared {
    /// The next job this thread may take: light first; heavy ones only if `any`.
    fn next(&self, any: bool) -> Option<Job> {
        let mut q = lock(&self.queues);
        loop {
            if q.stopped {
                return None;
            }
            if let Some(job) = q.light.pop_front() {
                return Some(job);
            }
            if any && let Some(job) = q.heavy.pop_front() {
                return Some(job);
            }
            q = self
                .ready
                .wait(q)
                .unwrap_or_else(std::sync::PoisonError::into_inner);
        }
    }
}

fn work(shared: &Shared, health: &Health, any: bool) {
    while let Some(job) = shared.next(any) {
        let outcome = (job.solve)(job.deadline);
        health.finished(Instant::now());
        (job.done)(outcome);
    }
}

/// The solver threads and their queues.
pub struct Pool {
    shared: Arc<Shared>,
    health: Arc<Health>,
    heavy_units: u64,
}

impl Drop for Pool {
    fn drop(&mut self) {
        lock(&self.shared.queues).stopped = true;
        self.shared.ready.notify_all();
    }
}

impl Pool {
    /// Start `threads` solver threads (the first for light requests only) behind queues of
    /// `capacity` requests; a request of more than `heavy_units` work units is heavy.
    pub fn start(threads: usize, capacity: usize, heavy_units: u64) -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            queues: Mutex::new(Queues::default()),
            ready: Condvar::new(),
            capacity,
        });
        let health = Arc::new(Health::new(Instant::now()));
        for i in 0..threads.max(1) {
            let (shared, health) = (shared.clone(), health.clone());
            // With one thread it takes everything; with more, thread 0 is kept for light work.
            let any = i > 0 || threads <= 1;
            std::thread::Builder::new()
                .name(format!("ikq-solve-{i}"))
                .spawn(move || work(&shared, &health, any))?;
        }
        Ok(Self {
            shared,
            health,
            heavy_units,
        })
    }

    pub fn health(&self) -> &Arc<Health> {
        &self.health
    }

    /// Queue a request of `work_units` for `corrector`; `done` gets its solve on the solver
    /// thread that finishes it (a request still queued at `deadline` is answered `UNAVAILABLE`
    /// unsolved, one being solved stops at its next step), or at once, here, `UNAVAILABLE`
    /// where the queue is full.
    pub fn submit<const N: usize>(
        &self,
        corrector: Arc<Corrector<N>>,
        request: Request<N>,
        work_units: u64,
        deadline: Instant,
        done: Done,
    ) {
        let heavy = work_units > self.heavy_units;
        {
            let mut q = lock(&self.shared.queues);
            let queue = if heavy { &mut q.heavy } else { &mut q.light };
            if queue.len() >= self.shared.capacity {
                let waiting = queue.len();
                drop(q);
                done(Err(unavailable(format!(
                    "the corrector is busy ({waiting} requests waiting); hold and ask again"
                ))));
                return;
            }
            self.health.started(Instant::now());
            queue.push_back(Job {
                solve: Box::new(move |deadline| solve_before(&corrector, &request, deadline)),
                deadline,
                done,
            });
        }
        // Any thread takes a light job: wake one. A heavy one only the others take: wake all,
        // so the light-only thread cannot swallow the only wake-up.
        if heavy {
            self.shared.ready.notify_all();
        } else {
            self.shared.ready.notify_one();
        }
    }

    /// [`Self::submit`], waited for asynchronously, at most until shortly after `deadline`.
    pub async fn solve<const N: usize>(
        &self,
        corrector: Arc<Corrector<N>>,
        request: Request<N>,
        work_units: u64,
        deadline: Instant,
    ) -> Solved {
        let (reply, answer) = tokio::sync::oneshot::channel();
        let done: Done = Box::new(move |solved| {
            let _ = reply.send(solved); // the asker may have given up
        });
        self.submit(corrector, request, work_units, deadline, done);
        // The answer is due at the deadline: a solve still running then stops at its next
        // step on its own (it checks the same deadline), and a thread stuck beyond that is the
        // watchdog's business; the asker hears UNAVAILABLE now.
        let due = deadline + Duration::from_millis(5);
        match tokio::time::timeout_at(due.into(), answer).await {
            Ok(Ok(solved)) => solved,
            Ok(Err(_)) => Err(unavailable("the solver dropped the request")),
            Err(_) => Err(unavailable("no solve finished before the deadline")),
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_becomes_an_internal_error() {
        let e = guarded::<()>(|| panic!("boom")).unwrap_err();
        assert_eq!(e.code, ErrorCode::Internal as i32);
        assert!(e.message.contains("boom"), "{e}");
        assert_eq!(guarded(|| Ok(3)).unwrap(), 3);
    }

    #[test]
    fn a_submitted_request_is_answered_on_the_solver_thread_and_a_late_one_unsolved() {
        let model = ikinqp::RobotModel::load("kinova3").unwrap();
        let corrector = Arc::new(Corrector::<7>::new(model).unwrap());
        let q0 = corrector.model().home;
        let request = || Request {
            q0,
            qd0: ikinqp::JointVector::<7>::zeros(),
            proposal: ikinqp::Proposal::Joints(q0.add_scalar(0.05)),
            q_last_safe: None,
            obstacles: Arc::from(Vec::new()),
            params: corrector.default_params(),
        };
        let pool = Pool::start(1, 4, 20_000).unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        for deadline in [
            Instant::now() + Duration::from_secs(5),
            Instant::now() - Duration::from_millis(1),
        ] {
            let tx = tx.clone();
            let done: Done = Box::new(move |solved| {
                let thread = std::thread::current().name().map(str::to_owned);
                tx.send((thread, solved)).unwrap();
            });
            pool.submit(corrector.clone(), request(), 1, deadline, done);
        }
        let (thread, solved) = rx.recv_timeout(Duration::from_secs(5)).unwrap();
        assert_eq!(thread.as_deref(), Some("ikq-solve-0"));
        let (correction, solve_us) = solved.unwrap();
        assert!(solve_us > 0.0 && !correction.points.is_empty());
        let (thread, late) = rx.recv_timeout(Duration::from_secs(5)).unwrap();
        assert_eq!(thread.as_deref(), Some("ikq-solve-0"));
        let e = late.unwrap_err();
        assert_eq!(e.code, ErrorCode::Unavailable as i32);
        assert!(e.message.contains("deadline passed"), "{e}");
        assert_eq!(pool.health().pending(), 0);
    }

    #[test]
    fn the_watchdog_sees_waiting_requests_with_no_progress() {
        let t0 = Instant::now();
        let h = Health::new(t0);
        let w = Duration::from_secs(2);
        assert!(
            !h.stalled(t0 + Duration::from_secs(10), w),
            "idle is healthy"
        );
        h.started(t0 + Duration::from_secs(10));
        assert!(!h.stalled(t0 + Duration::from_secs(11), w));
        assert!(h.stalled(t0 + Duration::from_secs(13), w));
        h.finished(t0 + Duration::from_secs(13));
        assert!(!h.stalled(t0 + Duration::from_secs(20), w));
    }
}
