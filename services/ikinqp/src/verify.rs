//! Exact verification of one rollout step: the step's configuration is checked with exact
//! distances; a step that fails is halved towards the hardest braking the step allows until it
//! passes, or the rollout ends there (SAFE-1).

use crate::JointVector;
use crate::clearance::Clearance;
use crate::correct::Corrector;
use crate::error::{Error, Result};
use crate::geometry::WorldShape;
use crate::params::Params;

/// The clearance a step's point must keep. Normally the buffer plus the tracking margin, but
/// never more than where the arm already is (so a plan may start inside the margin and leave
/// it), and never less than the buffer. Heading for the failsafe from inside the buffer, the
/// point may not come closer than the start.
pub fn required_clearance_m(p: &Params, here: &Clearance, failsafe: bool) -> f64 {
    if failsafe {
        here.min_distance_m.min(p.buffer_m)
    } else {
        (p.buffer_m + p.tracking_margin_m)
            .min(here.min_distance_m)
            .max(p.buffer_m)
    }
}

/// One step to verify: from `q`, the QP's velocity `u` for `dt_s`, against `obstacles`.
pub struct StepCheck<'a, const N: usize> {
    pub step: usize,
    pub q: &'a JointVector<N>,
    pub u: JointVector<N>,
    /// The velocity the shrinks head for: the hardest braking inside the step's bounds.
    pub brake: JointVector<N>,
    pub required_m: f64,
    pub obstacles: &'a [WorldShape],
}

/// A step that passed: its (possibly shrunk) velocity, configuration and exact clearance, and
/// how many halvings it took.
pub struct Accepted<const N: usize = 7> {
    pub u: JointVector<N>,
    pub q: JointVector<N>,
    pub clearance: Clearance,
    pub shrinks: u32,
}

/// What verifying a step found.
pub enum Verdict<const N: usize = 7> {
    /// A version of the step passed.
    Passed(Accepted<N>),
    /// None did (the rollout is truncated there): the clearance of the last version tried, the
    /// one nearest to braking, whose closest pair is what stopped the step.
    Failed(Clearance),
}

impl<const N: usize> Corrector<N> {
    /// Verify `check`, halving its velocity towards `brake` up to `max_shrinks` times.
    /// `keep_going` is asked before every re-check, so a deadline ends the work with
    /// [`Error::Deadline`].
    pub fn verify_step(
        &self,
        p: &Params,
        check: &StepCheck<'_, N>,
        keep_going: &dyn Fn() -> bool,
    ) -> Result<Verdict<N>> {
        let mut u = check.u;
        let mut attempt = 0;
        loop {
            let q_next = check.q + u * p.dt_s;
            if !q_next.iter().all(|v| v.is_finite()) {
                return Err(Error::Numeric {
                    step: check.step,
                    reason: "a step's configuration is not finite".into(),
                });
            }
            let next = self.clearance(&q_next, check.obstacles, p.influence_m);
            if next.min_distance_m >= check.required_m {
                return Ok(Verdict::Passed(Accepted {
                    u,
                    q: q_next,
                    clearance: next,
                    shrinks: attempt,
                }));
            }
            if attempt == p.max_shrinks {
                return Ok(Verdict::Failed(next));
            }
            if !keep_going() {
                return Err(Error::Deadline {
                    steps_done: check.step,
                    steps: p.steps(),
                });
            }
            attempt += 1;
            u = check.brake + (u - check.brake) * 0.5;
        }
    }
}
