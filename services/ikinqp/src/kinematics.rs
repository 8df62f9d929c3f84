//! Forward kinematics and point Jacobians of the serial arm.

use nalgebra::{Isometry3, Matrix3xX, Point3, SMatrix, UnitQuaternion};

use crate::model::RobotModel;
use crate::{DOF, JointVector};

/// Translational Jacobian of a point: 3 rows (x, y, z), one column per joint.
pub type PointJacobian = SMatrix<f64, 3, DOF>;

/// World pose of every link: index 0 = base, 1..=7 = arm links, 8 = end effector.
pub fn forward(model: &RobotModel, q: &JointVector) -> Vec<Isometry3<f64>> {
    let mut frames = Vec::with_capacity(DOF + 2);
    let mut world_from_link = model.world_from_base;
    frames.push(world_from_link);
    for (joint, &angle) in model.joints.iter().zip(q.iter()) {
        world_from_link = world_from_link
            * joint.parent_from_joint
            * UnitQuaternion::from_axis_angle(&joint.axis, angle);
        frames.push(world_from_link);
    }
    frames.push(world_from_link * model.last_from_eef);
    frames
}

/// Jacobian of a point fixed to `link`, given in world coordinates, with respect to q:
/// column j = z_j × (p − o_j) for every joint j that moves the link, zero otherwise.
pub fn point_jacobian(
    model: &RobotModel,
    frames: &[Isometry3<f64>],
    link: usize,
    point_world: &Point3<f64>,
) -> PointJacobian {
    let mut jac = PointJacobian::zeros();
    let moving = link.min(DOF);
    for j in 0..moving {
        let frame = &frames[j + 1];
        let axis = frame.rotation * model.joints[j].axis.into_inner();
        let lever = point_world - Point3::from(frame.translation.vector);
        jac.set_column(j, &axis.cross(&lever));
    }
    jac
}

/// Finite-difference Jacobian (central differences), for tests and diagnostics.
pub fn point_jacobian_fd(
    model: &RobotModel,
    q: &JointVector,
    link: usize,
    point_link: &Point3<f64>,
    step_rad: f64,
) -> Matrix3xX<f64> {
    let mut jac = Matrix3xX::zeros(DOF);
    for j in 0..DOF {
        let mut qp = *q;
        let mut qm = *q;
        qp[j] += step_rad;
        qm[j] -= step_rad;
        let pp = forward(model, &qp)[link] * point_link;
        let pm = forward(model, &qm)[link] * point_link;
        jac.set_column(j, &((pp - pm) / (2.0 * step_rad)));
    }
    jac
}
