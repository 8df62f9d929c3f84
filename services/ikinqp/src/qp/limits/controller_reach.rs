//! What the arm's position controller can do in one step, for `tracking_model = "pd"`.
//!
//! The simulated arm is driven by a joint position controller: each control step sets a
//! set-point s = q + δ with |δ| ≤ `setpoint_limit_rad`, and the controller applies
//! q̈ = kp (s − q) − kd q̇ (kd = 2 √kp · damping_ratio; robosuite scales it by the mass matrix
//! and compensates gravity and Coriolis terms, so the joints decouple). Over one step Δt the
//! exact solution is linear:
//!
//! Δq = c q̇ + b δ,   q̇' = e q̇ + f δ
//!
//! with (1 − b, c; −f, e) = exp(Δt · (0, 1; −kp, −kd)). So the step's motion u = Δq / Δt can only
//! lie in the box (c q̇ ± b δ_max) / Δt: momentum carries the arm, and it cannot stop dead. The
//! QP's decision variable stays u; the set-point that produces it is δ = (u Δt − c q̇) / b.

use nalgebra::Matrix2;

use crate::JointVector;
use crate::error::{Error, Result};
use crate::qp::Bounds;

/// Largest entry of Δt·A the matrix exponential is asked for (kp ≤ 1e4, damping ratio ≤ 10,
/// Δt ≤ 1 s stay well below it).
const MAX_EXPONENT_ENTRY: f64 = 1e7;

/// The controller's one-step response.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerReach {
    pub b: f64,
    pub c: f64,
    pub e: f64,
    pub f: f64,
    pub setpoint_limit_rad: f64,
    pub dt_s: f64,
}

impl ControllerReach {
    /// The one-step response of a controller with stiffness `kp` and `damping_ratio`. The
    /// inputs must be finite and inside their `Params` ranges (the matrix exponential of huge
    /// entries does not terminate); a response that is not finite, or in which a set-point
    /// barely moves the arm (b ≤ 1e-12), is refused.
    pub fn new(kp: f64, damping_ratio: f64, setpoint_limit_rad: f64, dt_s: f64) -> Result<Self> {
        let kd = 2.0 * kp.sqrt() * damping_ratio;
        let step = Matrix2::new(0.0, 1.0, -kp, -kd) * dt_s;
        if !(step.iter().all(|v| v.is_finite()) && step.amax() <= MAX_EXPONENT_ENTRY) {
            return Err(Error::invalid(
                "params.controller_kp",
                format!(
                    "the controller model kp·dt² = {}, kd·dt = {} is outside what it can represent",
                    kp * dt_s * dt_s,
                    kd * dt_s
                ),
            ));
        }
        let m = step.exp();
        let r = Self {
            b: 1.0 - m[(0, 0)],
            c: m[(0, 1)],
            e: m[(1, 1)],
            f: -m[(1, 0)],
            setpoint_limit_rad,
            dt_s,
        };
        if ![r.b, r.c, r.e, r.f].iter().all(|v| v.is_finite()) || r.b <= 1e-12 {
            return Err(Error::invalid(
                "params.controller_kp",
                format!("the controller's one-step response is degenerate: {r:?}"),
            ));
        }
        Ok(r)
    }

    /// The response over `dt_s` of the controller `p` describes (its kp, damping ratio and
    /// set-point limit).
    pub fn of(p: &crate::Params, dt_s: f64) -> Result<Self> {
        Self::new(
            p.controller_kp,
            p.controller_damping_ratio,
            p.setpoint_limit_rad,
            dt_s,
        )
    }

    /// The velocities u reachable in one step from joint velocity `qd`.
    pub fn bounds<const N: usize>(&self, qd: &JointVector<N>) -> Bounds<N> {
        let drift = qd * (self.c / self.dt_s);
        let reach = self.b * self.setpoint_limit_rad / self.dt_s;
        Bounds {
            lower: drift.add_scalar(-reach),
            upper: drift.add_scalar(reach),
        }
    }

    /// The set-point offset δ that makes the step move by u Δt.
    pub fn setpoint_offset<const N: usize>(
        &self,
        u: &JointVector<N>,
        qd: &JointVector<N>,
    ) -> JointVector<N> {
        (u * self.dt_s - qd * self.c) / self.b
    }

    /// The joint velocity at the end of the step.
    pub fn next_velocity<const N: usize>(
        &self,
        qd: &JointVector<N>,
        delta: &JointVector<N>,
    ) -> JointVector<N> {
        qd * self.e + delta * self.f
    }

    /// Where one step with set-point offset δ takes the arm from (q, q̇): (q + c q̇ + b δ, q̇').
    pub fn step<const N: usize>(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        delta: &JointVector<N>,
    ) -> (JointVector<N>, JointVector<N>) {
        (
            q + qd * self.c + delta * self.b,
            self.next_velocity(qd, delta),
        )
    }
}

/// The arm's joint-position controller as the corrector models it (`params.tracking_model`),
/// for callers that imagine the arm moving with the same model the corrector plans with (the
/// loop's imagined policy, `ikq_sim.detour`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ModelledController {
    /// "velocity": the arm arrives at each set-point, at the step's mean velocity.
    Velocity { setpoint_limit_rad: f64, dt_s: f64 },
    /// "pd": the controller's exact one-step response.
    Pd(ControllerReach),
}

impl ModelledController {
    /// The controller `p` describes (its tracking model, kp, damping ratio, set-point limit and
    /// `dt_s`).
    pub fn of(p: &crate::Params) -> Result<Self> {
        Ok(match p.tracking_model {
            crate::params::TrackingModel::Velocity => Self::Velocity {
                setpoint_limit_rad: p.setpoint_limit_rad,
                dt_s: p.dt_s,
            },
            crate::params::TrackingModel::Pd => Self::Pd(ControllerReach::of(p, p.dt_s)?),
        })
    }

    /// One control step of one joint: from (q, q̇) with the set-point q + δ (δ clipped to the
    /// set-point limit), the joint position and velocity a step later.
    pub fn step(&self, q: f64, qd: f64, delta: f64) -> (f64, f64) {
        match *self {
            Self::Velocity {
                setpoint_limit_rad,
                dt_s,
            } => {
                let d = delta.clamp(-setpoint_limit_rad, setpoint_limit_rad);
                (q + d, d / dt_s)
            }
            Self::Pd(r) => {
                let d = delta.clamp(-r.setpoint_limit_rad, r.setpoint_limit_rad);
                (q + r.c * qd + r.b * d, r.e * qd + r.f * d)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    type JointVector = nalgebra::SVector<f64, 7>;

    /// The closed form against a fine explicit integration of the same ODE.
    #[test]
    fn one_step_matches_integrating_the_controller() {
        let r = ControllerReach::new(50.0, 0.25, 0.05, 0.05).expect("valid");
        let kd = 2.0 * 50f64.sqrt() * 0.25;
        let (q0, v0, delta) = (0.3, -0.4, 0.05);
        let (mut q, mut v) = (q0, v0);
        let n = 100_000;
        let h = 0.05 / n as f64;
        for _ in 0..n {
            let a = 50.0 * (q0 + delta - q) - kd * v;
            v += a * h;
            q += v * h;
        }
        assert!((q - (q0 + r.c * v0 + r.b * delta)).abs() < 1e-6, "{q}");
        assert!((v - (r.e * v0 + r.f * delta)).abs() < 1e-4, "{v}");
        let u = JointVector::repeat((q - q0) / 0.05);
        let d = r.setpoint_offset(&u, &JointVector::repeat(v0));
        assert!((d[0] - delta).abs() < 1e-4);
        let (q1, v1) = r.step(
            &JointVector::repeat(q0),
            &JointVector::repeat(v0),
            &JointVector::repeat(delta),
        );
        assert!((q1[3] - q).abs() < 1e-6 && (v1[3] - v).abs() < 1e-4);
    }

    /// The modelled step clips the set-point to the controller's reach, and under "velocity"
    /// arrives at it; under "pd" it is the controller's response.
    #[test]
    fn the_modelled_step_follows_the_tracking_model() {
        let mut p = crate::Params {
            tracking_model: crate::params::TrackingModel::Velocity,
            ..crate::Params::default()
        };
        let limit = p.setpoint_limit_rad;
        let (q1, v1) = ModelledController::of(&p)
            .expect("valid")
            .step(0.1, 0.2, 1.0);
        assert!((q1 - (0.1 + limit)).abs() < 1e-12, "{q1}");
        assert!((v1 - limit / p.dt_s).abs() < 1e-12, "{v1}");
        p.tracking_model = crate::params::TrackingModel::Pd;
        let r = ControllerReach::of(&p, p.dt_s).expect("valid");
        let (q1, v1) = ModelledController::of(&p)
            .expect("valid")
            .step(0.1, 0.2, 1.0);
        let (q, qd) = (JointVector::repeat(0.1), JointVector::repeat(0.2));
        let want = r.step(&q, &qd, &JointVector::repeat(limit));
        assert_eq!((q1, v1), (want.0[0], want.1[0]));
        assert!(q1 < 0.1 + limit, "the arm lags its set-point: {q1}");
    }

    /// What used to hang (kp = 1e80: the exponential's squaring never ends) or put NaN into a
    /// clamp (kp = 1e-300) is refused, naming the field.
    #[test]
    fn absurd_controllers_are_refused_not_computed() {
        for (kp, ratio) in [
            (1e80, 0.25),
            (f64::INFINITY, 0.25),
            (50.0, 1e300),
            (1e-300, 0.25),
        ] {
            let e = ControllerReach::new(kp, ratio, 0.05, 0.05).expect_err("refused");
            assert!(
                matches!(&e, Error::Invalid { field, .. } if field == "params.controller_kp"),
                "{e}"
            );
        }
    }
}
