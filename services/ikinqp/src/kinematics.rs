//! Forward kinematics and point Jacobians of the serial arm.

use nalgebra::{Isometry3, Matrix3xX, Point3, SMatrix, UnitQuaternion};

use crate::JointVector;
use crate::model::RobotModel;

/// Translational Jacobian of a point: 3 rows (x, y, z), one column per joint.
pub type PointJacobian<const N: usize> = SMatrix<f64, 3, N>;

/// World pose of every link: index 0 = base, 1..=N = arm links, N + 1 = end effector.
pub fn forward<const N: usize>(model: &RobotModel<N>, q: &JointVector<N>) -> Vec<Isometry3<f64>> {
    let mut frames = Vec::with_capacity(N + 2);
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
pub fn point_jacobian<const N: usize>(
    model: &RobotModel<N>,
    frames: &[Isometry3<f64>],
    link: usize,
    point_world: &Point3<f64>,
) -> PointJacobian<N> {
    let mut jac = PointJacobian::<N>::zeros();
    let moving = link.min(N);
    for j in 0..moving {
        let frame = &frames[j + 1];
        let axis = frame.rotation * model.joints[j].axis.into_inner();
        let lever = point_world - Point3::from(frame.translation.vector);
        jac.set_column(j, &axis.cross(&lever));
    }
    jac
}

/// Geometric Jacobian of `link`'s frame, world coordinates: rows 0–2 the velocity of its
/// origin, rows 3–5 its angular velocity, per unit velocity of each joint.
pub fn frame_jacobian<const N: usize>(
    model: &RobotModel<N>,
    frames: &[Isometry3<f64>],
    link: usize,
) -> SMatrix<f64, 6, N> {
    let origin = Point3::from(frames[link].translation.vector);
    let linear = point_jacobian(model, frames, link, &origin);
    let mut jac = SMatrix::<f64, 6, N>::zeros();
    jac.fixed_rows_mut::<3>(0).copy_from(&linear);
    for j in 0..link.min(N) {
        let axis = frames[j + 1].rotation * model.joints[j].axis.into_inner();
        jac.fixed_view_mut::<3, 1>(3, j).copy_from(&axis);
    }
    jac
}

/// Finite-difference Jacobian (central differences), for tests and diagnostics.
pub fn point_jacobian_fd<const N: usize>(
    model: &RobotModel<N>,
    q: &JointVector<N>,
    link: usize,
    point_link: &Point3<f64>,
    step_rad: f64,
) -> Matrix3xX<f64> {
    let mut jac = Matrix3xX::zeros(N);
    for j in 0..N {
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

/// How far any point of the robot's collision shapes can move per radian of each joint, in any
/// configuration: joint j turns every shape beyond it about an axis through its origin, so a
/// point moves at most |p − o_j| per radian, and |p − o_j| is bounded by the link offsets out
/// to the shape's link plus the shape's farthest point from that link's origin (triangle
/// inequality, independent of q). Along any joint-space path from q to q', every point of the
/// shapes therefore moves at most D = Σ_j bound_j |q'_j − q_j|, and so does any shape of a
/// self pair seen from the other one's link (only the joints between them move it there):
/// every clearance at q' is at least the clearance at q minus D. The tube a measured
/// configuration must stay in for a certificate computed at q to still hold.
pub fn drift_bound_m_per_rad<const N: usize>(model: &RobotModel<N>) -> JointVector<N> {
    // offsets[i] = |origin of link i+1 − origin of link i|, for the links after the base.
    let mut offsets: Vec<f64> = model
        .joints
        .iter()
        .skip(1)
        .map(|j| j.parent_from_joint.translation.vector.norm())
        .collect();
    offsets.push(model.last_from_eef.translation.vector.norm());
    let reach_on_link = |link: usize| {
        model
            .shapes
            .iter()
            .filter(|s| s.link == link)
            .map(|s| {
                let c = &s.capsule;
                c.a.coords.norm().max(c.b.coords.norm()) + c.radius
            })
            .fold(0.0, f64::max)
    };
    JointVector::<N>::from_fn(|j, _| {
        // joint j turns links j+1..=eef; link j+1's origin is on its axis.
        let mut along = 0.0;
        let mut bound = 0.0f64;
        for link in j + 1..=model.eef_link() {
            bound = bound.max(along + reach_on_link(link));
            if link - 1 < offsets.len() {
                along += offsets[link - 1];
            }
        }
        bound
    })
}
