//! Collision shapes (capsules for the robot, boxes for the world) and exact signed distances
//! with witness points and normals, computed by parry3d. nalgebra is used everywhere else;
//! parry speaks glam, converted at this boundary only.

use nalgebra::{Isometry3, Point3, Unit, Vector3};
use parry3d_f64::math::{Pose, Rotation, Vector};
use parry3d_f64::query;
use parry3d_f64::shape::{Capsule as ParryCapsule, Cuboid};

/// A capsule: segment a–b swept by a ball of `radius`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    pub a: Point3<f64>,
    pub b: Point3<f64>,
    pub radius: f64,
}

impl Capsule {
    /// The capsule moved by `pose`.
    pub fn transformed(&self, pose: &Isometry3<f64>) -> Self {
        Self { a: pose * self.a, b: pose * self.b, radius: self.radius }
    }

    /// Smallest sphere around the capsule (centre, radius), for cheap lower bounds.
    pub fn bounding_sphere(&self) -> (Point3<f64>, f64) {
        (nalgebra::center(&self.a, &self.b), 0.5 * (self.b - self.a).norm() + self.radius)
    }

    fn to_parry(self) -> ParryCapsule {
        ParryCapsule::new(vector(&self.a.coords), vector(&self.b.coords), self.radius)
    }
}

/// An oriented box (table, mount part or obstacle).
#[derive(Debug, Clone, PartialEq)]
pub struct BoxShape {
    pub id: String,
    pub world_from_box: Isometry3<f64>,
    pub half_extents_m: Vector3<f64>,
    pose: Pose,
    cuboid: Cuboid,
}

impl BoxShape {
    pub fn new(id: String, world_from_box: Isometry3<f64>, half_extents_m: Vector3<f64>) -> Self {
        let q = world_from_box.rotation.quaternion();
        let pose = Pose::from_parts(
            vector(&world_from_box.translation.vector),
            Rotation::from_xyzw(q.i, q.j, q.k, q.w),
        );
        Self { id, world_from_box, half_extents_m, pose, cuboid: Cuboid::new(vector(&half_extents_m)) }
    }

    pub fn bounding_sphere(&self) -> (Point3<f64>, f64) {
        (Point3::from(self.world_from_box.translation.vector), self.half_extents_m.norm())
    }
}

/// Signed distance between two shapes (negative when they overlap), the witness point on each,
/// and the unit normal pointing from shape 1 towards shape 2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proximity {
    pub distance_m: f64,
    pub point1: Point3<f64>,
    pub point2: Point3<f64>,
    pub normal: Unit<Vector3<f64>>,
}

fn vector(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

fn point(v: Vector) -> Point3<f64> {
    Point3::new(v.x, v.y, v.z)
}

fn from_contact(c: query::Contact) -> Proximity {
    let n = Vector3::new(c.normal1.x, c.normal1.y, c.normal1.z);
    Proximity {
        distance_m: c.dist,
        point1: point(c.point1),
        point2: point(c.point2),
        normal: Unit::new_normalize(if n.norm() > 0.0 { n } else { Vector3::z() }),
    }
}

/// Lower bound on the distance between two shapes from their bounding spheres.
pub fn sphere_lower_bound(s1: (Point3<f64>, f64), s2: (Point3<f64>, f64)) -> f64 {
    (s1.0 - s2.0).norm() - s1.1 - s2.1
}

/// Capsule–capsule proximity, or `None` when they are farther apart than `prediction_m`.
pub fn capsule_capsule(c1: &Capsule, c2: &Capsule, prediction_m: f64) -> Option<Proximity> {
    query::contact(&Pose::IDENTITY, &c1.to_parry(), &Pose::IDENTITY, &c2.to_parry(), prediction_m)
        .ok()
        .flatten()
        .map(from_contact)
}

/// Capsule–box proximity, or `None` when they are farther apart than `prediction_m`.
pub fn capsule_box(c: &Capsule, b: &BoxShape, prediction_m: f64) -> Option<Proximity> {
    query::contact(&Pose::IDENTITY, &c.to_parry(), &b.pose, &b.cuboid, prediction_m)
        .ok()
        .flatten()
        .map(from_contact)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn cap(a: [f64; 3], b: [f64; 3], r: f64) -> Capsule {
        Capsule { a: a.into(), b: b.into(), radius: r }
    }

    #[test]
    fn parallel_capsules_distance_is_gap_minus_radii() {
        let p = capsule_capsule(&cap([0., 0., 0.], [1., 0., 0.], 0.1), &cap([0., 0.5, 0.], [1., 0.5, 0.], 0.05), 1.0)
            .expect("within prediction");
        assert_relative_eq!(p.distance_m, 0.35, epsilon = 1e-9);
        assert_relative_eq!(p.normal.y, 1.0, epsilon = 1e-9);
    }

    #[test]
    fn capsule_over_box_distance_and_penetration() {
        let table = BoxShape::new("t".into(), Isometry3::translation(0., 0., -0.5), Vector3::new(1., 1., 0.5));
        let above = capsule_box(&cap([0., 0., 0.3], [0.2, 0., 0.3], 0.1), &table, 1.0).expect("near");
        assert_relative_eq!(above.distance_m, 0.2, epsilon = 1e-9);
        assert_relative_eq!(above.normal.z, -1.0, epsilon = 1e-9);
        assert_relative_eq!(above.point2.z, 0.0, epsilon = 1e-9);
        let inside = capsule_box(&cap([0., 0., 0.05], [0.2, 0., 0.05], 0.1), &table, 1.0).expect("overlap");
        assert_relative_eq!(inside.distance_m, -0.05, epsilon = 1e-9);
        assert!(capsule_box(&cap([0., 0., 3.], [0., 0., 4.], 0.1), &table, 1.0).is_none());
    }

    #[test]
    fn rotated_box_uses_its_orientation() {
        let rot = Isometry3::new(Vector3::zeros(), Vector3::new(0., 0., std::f64::consts::FRAC_PI_4));
        let b = BoxShape::new("r".into(), rot, Vector3::new(0.1, 0.1, 0.1));
        // the box's corner points along +x after a 45° yaw: sqrt(2) * 0.1 from the centre
        let p = capsule_box(&cap([1., 0., 0.], [1., 0., 0.], 0.0), &b, 2.0).expect("near");
        assert_relative_eq!(p.distance_m, 1.0 - 0.1 * 2f64.sqrt(), epsilon = 1e-9);
    }
}
