//! Joint velocity limits: −q̇_max ≤ u ≤ q̇_max (also the position controller's per-step reach).

use crate::JointVector;
use crate::qp::Bounds;

pub fn bounds<const N: usize>(velocity_limit_rad_s: &JointVector<N>) -> Bounds<N> {
    Bounds {
        lower: -velocity_limit_rad_s,
        upper: *velocity_limit_rad_s,
    }
}
