//! Cost terms of the per-step QP. Each returns ½ uᵀ diag(h) u + cᵀ u (constants dropped).

use super::Objective;
use crate::JointVector;

/// w |q_k + u Δt − q_ref|²: track the reference position at the end of the step.
pub fn position_tracking<const N: usize>(
    w: f64,
    dt_s: f64,
    q_k: &JointVector<N>,
    q_ref: &JointVector<N>,
) -> Objective<N> {
    Objective {
        h_diag: JointVector::<N>::from_element(2.0 * w * dt_s * dt_s),
        c: (q_k - q_ref) * (2.0 * w * dt_s),
    }
}

/// w |u − v|²: track a velocity (the reference's, or the previous step's for smoothness).
pub fn velocity_tracking<const N: usize>(w: f64, v: &JointVector<N>) -> Objective<N> {
    Objective {
        h_diag: JointVector::<N>::from_element(2.0 * w),
        c: v * (-2.0 * w),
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
}
