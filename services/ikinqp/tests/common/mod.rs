//! What the integration tests share: the shipped arm, boxes, and a brute-force clearance that
//! does not use the corrector's pruning.

#![allow(dead_code)] // each test binary uses its own part

use ikinqp::Corrector;
use ikinqp::geometry::{self, BoxShape, WorldShape};
use ikinqp::kinematics::forward;
use ikinqp::model::box_pose;
use nalgebra::Vector3;

/// The shipped arms have 7 joints.
pub type JointVector = ikinqp::JointVector<7>;
pub type RobotModel = ikinqp::RobotModel<7>;

/// The task's start pose, from the shipped model.
pub fn home() -> JointVector {
    RobotModel::shipped().expect("model").home
}

pub fn corrector() -> Corrector {
    Corrector::new(RobotModel::shipped().expect("model")).expect("corrector")
}

/// The shipped models whose arm has `joints` joints (the default first).
pub fn shipped_with(joints: usize) -> Vec<&'static str> {
    ikinqp::model::shipped_names()
        .into_iter()
        .filter(|n| {
            ikinqp::model::ModelFiles::named(n)
                .and_then(|f| f.joint_count())
                .ok()
                == Some(joints)
        })
        .collect()
}

/// The corrector of the `i`-th shipped 7-joint robot model (0: the default).
pub fn shipped_corrector(i: usize) -> Corrector {
    let name = shipped_with(7)[i];
    Corrector::new(RobotModel::named(name).expect("model")).expect("corrector")
}

pub fn obstacle(id: &str, c: [f64; 3], h: [f64; 3]) -> WorldShape {
    WorldShape::Box(BoxShape::new(
        id.into(),
        box_pose(c, [1.0, 0.0, 0.0, 0.0]),
        Vector3::from(h),
    ))
}

/// Brute force, independent of the corrector's pruning: min distance over every pair (a grown
/// box's, [`BoxShape::margin_m`], included).
pub fn brute_force_min_distance(c: &Corrector, q: &JointVector, obstacles: &[WorldShape]) -> f64 {
    let m = c.model();
    let shapes = c.world_shapes(&forward(m, q));
    let mut best = f64::INFINITY;
    for (i, s) in m.shapes.iter().enumerate() {
        if s.link == 0 {
            continue;
        }
        for b in m.environment.iter().chain(obstacles) {
            if let Some(p) = b.proximity(&shapes[i], 10.0) {
                best = best.min(p.distance_m);
            }
        }
    }
    for &(i, j) in &m.self_pairs {
        if let Some(p) = geometry::capsule_capsule(&shapes[i], &shapes[j], 10.0) {
            best = best.min(p.distance_m);
        }
    }
    best
}

/// The arm's distance to `obstacles` alone (not the table, the mount or itself).
pub fn distance_to(c: &Corrector, q: &JointVector, obstacles: &[WorldShape]) -> f64 {
    let m = c.model();
    let shapes = c.world_shapes(&forward(m, q));
    let mut best = f64::INFINITY;
    for (i, s) in m.shapes.iter().enumerate() {
        for o in obstacles {
            if s.link != 0
                && let Some(p) = o.proximity(&shapes[i], 10.0)
            {
                best = best.min(p.distance_m);
            }
        }
    }
    best
}
