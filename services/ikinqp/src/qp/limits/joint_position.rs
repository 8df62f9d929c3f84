//! Joint position limits: q_min + ε ≤ q_k + u Δt ≤ q_max − ε.
//!
//! When q_k already sits inside the margin ε the bound only forbids going deeper (u = 0 stays
//! allowed), so the limit never makes the QP infeasible.

use crate::JointVector;
use crate::qp::Bounds;

pub fn bounds<const N: usize>(
    q_k: &JointVector<N>,
    lower: &JointVector<N>,
    upper: &JointVector<N>,
    margin_rad: f64,
    dt_s: f64,
) -> Bounds<N> {
    let lo = (lower.add_scalar(margin_rad) - q_k) / dt_s;
    let hi = (upper.add_scalar(-margin_rad) - q_k) / dt_s;
    Bounds {
        lower: lo.map(|v| v.min(0.0)),
        upper: hi.map(|v| v.max(0.0)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    type JointVector = nalgebra::SVector<f64, 7>;

    #[test]
    fn inside_the_margin_only_deeper_motion_is_blocked() {
        let lower = JointVector::from_element(-1.0);
        let upper = JointVector::from_element(1.0);
        let b = bounds(
            &JointVector::from_element(0.995),
            &lower,
            &upper,
            0.01,
            0.05,
        );
        assert_eq!(b.upper, JointVector::zeros());
        assert!(b.lower[0] < -30.0);
        let free = bounds(&JointVector::zeros(), &lower, &upper, 0.01, 0.05);
        assert!((free.upper[0] - 0.99 / 0.05).abs() < 1e-12);
    }
}
