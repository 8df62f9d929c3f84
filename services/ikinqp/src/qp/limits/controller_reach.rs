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
use crate::qp::Bounds;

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
    pub fn new(kp: f64, damping_ratio: f64, setpoint_limit_rad: f64, dt_s: f64) -> Self {
        let kd = 2.0 * kp.sqrt() * damping_ratio;
        let m = (Matrix2::new(0.0, 1.0, -kp, -kd) * dt_s).exp();
        Self {
            b: 1.0 - m[(0, 0)],
            c: m[(0, 1)],
            e: m[(1, 1)],
            f: -m[(1, 0)],
            setpoint_limit_rad,
            dt_s,
        }
    }

    /// The velocities u reachable in one step from joint velocity `qd`.
    pub fn bounds(&self, qd: &JointVector) -> Bounds {
        let drift = qd * (self.c / self.dt_s);
        let reach = self.b * self.setpoint_limit_rad / self.dt_s;
        Bounds {
            lower: drift.add_scalar(-reach),
            upper: drift.add_scalar(reach),
        }
    }

    /// The set-point offset δ that makes the step move by u Δt.
    pub fn setpoint_offset(&self, u: &JointVector, qd: &JointVector) -> JointVector {
        (u * self.dt_s - qd * self.c) / self.b
    }

    /// The joint velocity at the end of the step.
    pub fn next_velocity(&self, qd: &JointVector, delta: &JointVector) -> JointVector {
        qd * self.e + delta * self.f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed form against a fine explicit integration of the same ODE.
    #[test]
    fn one_step_matches_integrating_the_controller() {
        let r = ControllerReach::new(50.0, 0.25, 0.05, 0.05);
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
    }
}
