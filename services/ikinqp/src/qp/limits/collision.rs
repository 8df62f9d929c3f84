//! Collision avoidance, linearised at the current configuration:
//!
//! d_ij + Δt · n_ijᵀ (J_j(p_j) − J_i(p_i)) u ≥ d_target
//!
//! for every robot–obstacle and robot–robot pair closer than the influence distance; n points
//! from the robot shape i to the other shape j, J of a fixed obstacle is zero. As a row:
//! Δt nᵀ(J_i − J_j) u ≤ gain · max(d − d_target, 0).
//!
//! `gain` = 1 is the plain linearised constraint (one step may close the whole gap); a smaller
//! gain is a velocity damper: each step closes at most that share of the remaining gap, so the
//! arm slows down as it nears an obstacle instead of stopping dead at the buffer, which a
//! position-controlled arm with momentum cannot do. The `max` keeps u = 0 feasible for pairs
//! already inside the target band: they may not get closer. With `retreat_m` > 0 (failsafe)
//! such pairs must instead move apart by that much per step, so curvature cannot eat the step.

use crate::geometry::Proximity;
use crate::kinematics::point_jacobian;
use crate::model::RobotModel;
use crate::qp::Row;

/// One close pair: shape 1 is on robot link `link1`; shape 2 on `link2` (None = fixed world).
#[derive(Debug, Clone, Copy)]
pub struct Pair {
    pub link1: usize,
    pub link2: Option<usize>,
    pub proximity: Proximity,
}

/// How the collision rows are shaped (see the module docs).
#[derive(Debug, Clone, Copy)]
pub struct Shaping {
    pub target_m: f64,
    pub gain: f64,
    pub retreat_m: f64,
}

pub fn rows<const N: usize>(
    model: &RobotModel<N>,
    frames: &[nalgebra::Isometry3<f64>],
    pairs: &[Pair],
    shaping: Shaping,
    dt_s: f64,
) -> Vec<Row<N>> {
    pairs
        .iter()
        .map(|pair| {
            let p = &pair.proximity;
            let mut rel = point_jacobian(model, frames, pair.link1, &p.point1);
            if let Some(link2) = pair.link2 {
                rel -= point_jacobian(model, frames, link2, &p.point2);
            }
            let g = (p.normal.transpose() * rel) * dt_s;
            let gap = p.distance_m - shaping.target_m;
            let h = if gap > 0.0 {
                shaping.gain * gap
            } else {
                -shaping.retreat_m
            };
            Row { g, h }
        })
        .collect()
}
