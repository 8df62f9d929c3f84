//! Cost terms of the per-step QP. Each returns ½ uᵀ diag(h) u + cᵀ u (constants dropped).

use nalgebra::{SMatrix, Vector6};

use super::Objective;
use crate::JointVector;

/// w |q_k + u Δt − q_ref|²: track the reference position at the end of the step.
pub fn position_tracking<const N: usize>(
    w: f64,
    dt_s: f64,
    q_k: &JointVector<N>,
    q_ref: &JointVector<N>,
) -> Objective<N> {
    Objective::diagonal(
        JointVector::<N>::from_element(2.0 * w * dt_s * dt_s),
        (q_k - q_ref) * (2.0 * w * dt_s),
    )
}

/// w |u − v|²: track a velocity (the reference's, or the previous step's for smoothness).
pub fn velocity_tracking<const N: usize>(w: f64, v: &JointVector<N>) -> Objective<N> {
    Objective::diagonal(JointVector::<N>::from_element(2.0 * w), v * (-2.0 * w))
}

/// w_p |J_p u Δt − e_p|² + w_r |J_r u Δt − e_r|²: move the end effector by the pose error
/// e = (position, rotation vector) over the step, J its frame Jacobian (rows: position, then
/// angular velocity). The inverse kinematics as a cost (mink's `FrameTask`); its Hessian
/// 2 Δt² Jᵀ W J couples the joints, and leaves J's null space to the other terms.
pub fn pose_tracking<const N: usize>(
    w_position: f64,
    w_orientation: f64,
    dt_s: f64,
    jac: &SMatrix<f64, 6, N>,
    error: &Vector6<f64>,
) -> Objective<N> {
    let w = Vector6::new(
        w_position,
        w_position,
        w_position,
        w_orientation,
        w_orientation,
        w_orientation,
    );
    let weighted = SMatrix::<f64, 6, 6>::from_diagonal(&w) * jac;
    Objective {
        h_diag: JointVector::<N>::zeros(),
        c: weighted.transpose() * error * (-2.0 * dt_s),
        h_dense: Some(jac.transpose() * weighted * (2.0 * dt_s * dt_s)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    type JointVector = nalgebra::SVector<f64, 7>;
    use approx::assert_relative_eq;

    #[test]
    fn position_term_minimum_lands_on_the_reference() {
        let q = JointVector::from_element(0.3);
        let r = JointVector::from_element(0.5);
        let o = position_tracking(10.0, 0.05, &q, &r);
        let u = -o.c.component_div(&o.h_diag);
        assert_relative_eq!(q + u * 0.05, r, epsilon = 1e-12);
    }

    /// With a Jacobian of full row rank and a little damping, the minimiser moves the frame by
    /// the error in one step (to the damping's share).
    #[test]
    fn pose_term_minimum_moves_the_frame_by_the_error() {
        let jac = SMatrix::<f64, 6, 7>::from_fn(|r, c| ((r * 7 + c) as f64 * 1.7).powi(2).sin());
        let e = Vector6::new(0.01, -0.02, 0.005, 0.03, 0.0, -0.01);
        let dt = 0.05;
        let o =
            pose_tracking(1e4, 1e3, dt, &jac, &e) + velocity_tracking(1e-6, &JointVector::zeros());
        let u = o.minimiser().expect("positive definite");
        assert_relative_eq!(jac * u * dt, e, epsilon = 1e-6);
    }
}
