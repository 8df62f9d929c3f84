//! Joint velocity limits: −q̇_max ≤ u ≤ q̇_max (also the position controller's per-step reach).

use crate::qp::Bounds;
use crate::JointVector;

pub fn bounds(velocity_limit_rad_s: &JointVector) -> Bounds {
    Bounds { lower: -velocity_limit_rad_s, upper: *velocity_limit_rad_s }
}
