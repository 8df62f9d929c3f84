//! Exact verification of one rollout step: the step's configuration is checked against the
//! joint position limits and with exact distances; a step that fails is halved towards the
//! hardest braking the step allows until it passes, or the rollout ends there (SAFE-1, SAFE-2).

use crate::JointVector;
use crate::clearance::Clearance;
use crate::error::{Error, Result};
use crate::geometry::WorldShape;
use crate::model::RobotModel;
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

/// The joint positions a point may take (rad): each joint's range, widened to the measured
/// start where that lies outside it (the start is never taken further out).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionLimits<const N: usize> {
    pub lower: JointVector<N>,
    pub upper: JointVector<N>,
}

impl<const N: usize> PositionLimits<N> {
    /// The first joint of `q` outside the limits (beyond rounding), with which side.
    pub fn violated(&self, q: &JointVector<N>) -> Option<(usize, Side)> {
        const TOL_RAD: f64 = 1e-9;
        (0..N).find_map(|i| {
            if q[i] < self.lower[i] - TOL_RAD {
                Some((i, Side::Lower))
            } else if q[i] > self.upper[i] + TOL_RAD {
                Some((i, Side::Upper))
            } else {
                None
            }
        })
    }
}

/// Which end of a joint's range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    Lower,
    Upper,
}

/// One step to verify: from `q`, the QP's velocity `u` for `dt_s`, against `obstacles` and
/// `limits`.
pub struct StepCheck<'a, const N: usize> {
    pub step: usize,
    pub q: &'a JointVector<N>,
    pub u: JointVector<N>,
    /// The velocity the shrinks head for: the hardest braking inside the step's bounds.
    pub brake: JointVector<N>,
    pub required_m: f64,
    pub obstacles: &'a [WorldShape],
    pub limits: &'a PositionLimits<N>,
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
    /// None did (the rollout is truncated there): what stopped the last version tried, the one
    /// nearest to braking.
    Failed(Refusal),
}

/// Why the last version of a failed step was refused.
pub enum Refusal {
    /// It left this joint's range on that side (the controller's momentum can carry the arm
    /// past a limit that no set-point then keeps it inside).
    JointLimit { joint: usize, side: Side },
    /// Its clearance fell short; the closest pair is what stopped it.
    Clearance(Clearance),
}

/// Verify `check`, halving its velocity towards `brake` up to `max_shrinks` times.
/// `keep_going` is asked before every re-check, so a deadline ends the work with
/// [`Error::Deadline`].
pub fn verify_step<const N: usize>(
    model: &RobotModel<N>,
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
        let refusal = match check.limits.violated(&q_next) {
            Some((joint, side)) => Refusal::JointLimit { joint, side },
            None => {
                let next = model.clearance(&q_next, check.obstacles, p.influence_m);
                if next.min_distance_m >= check.required_m {
                    return Ok(Verdict::Passed(Accepted {
                        u,
                        q: q_next,
                        clearance: next,
                        shrinks: attempt,
                    }));
                }
                Refusal::Clearance(next)
            }
        };
        if attempt == p.max_shrinks {
            return Ok(Verdict::Failed(refusal));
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
