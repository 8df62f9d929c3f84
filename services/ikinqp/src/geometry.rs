//! Collision shapes (capsules for the robot; boxes and capsules for the world) and exact signed distances
//! with witness points and normals, computed by parry3d. nalgebra is used everywhere else;
//! parry speaks glam, converted at this boundary only.

use nalgebra::{Isometry3, Point3, Unit, Vector3};
use parry3d_f64::math::{Pose, Rotation, Vector};
use parry3d_f64::query;
use parry3d_f64::shape::{Capsule as ParryCapsule, Cuboid};

/// What a moving obstacle declares of how it can move; a bound it leaves out is the request's
/// (`obstacle_speed_m_s`, `obstacle_accel_m_s2`), as the motion module resolves it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MotionBounds {
    pub max_speed_m_s: Option<f64>,
    pub max_accel_m_s2: Option<f64>,
}

impl MotionBounds {
    pub fn is_empty(&self) -> bool {
        self.max_speed_m_s.is_none() && self.max_accel_m_s2.is_none()
    }
}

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
        Self {
            a: pose * self.a,
            b: pose * self.b,
            radius: self.radius,
        }
    }

    /// Smallest sphere around the capsule (centre, radius), for cheap lower bounds.
    pub fn bounding_sphere(&self) -> (Point3<f64>, f64) {
        (
            nalgebra::center(&self.a, &self.b),
            0.5 * (self.b - self.a).norm() + self.radius,
        )
    }

    fn to_parry(self) -> ParryCapsule {
        ParryCapsule::new(vector(&self.a.coords), vector(&self.b.coords), self.radius)
    }
}

/// An oriented box (table, mount part or obstacle), possibly moving and possibly grown.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxShape {
    pub id: String,
    pub world_from_box: Isometry3<f64>,
    pub half_extents_m: Vector3<f64>,
    /// The box grown by this much in every direction (a rounded box): where a prediction
    /// ([`WorldShape::swept`]) is unsure. 0 for a measured box.
    pub margin_m: f64,
    /// The velocity of its centre (m/s) when it moves ([`WorldShape::swept`]); None: fixed.
    pub velocity_m_s: Option<Vector3<f64>>,
    /// What a moving box declares of how it can move (SAFE-14); none: the request's defaults.
    pub bounds: MotionBounds,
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
        Self {
            id,
            world_from_box,
            half_extents_m,
            margin_m: 0.0,
            velocity_m_s: None,
            bounds: MotionBounds::default(),
            pose,
            cuboid: Cuboid::new(vector(&half_extents_m)),
        }
    }

    /// The same box, moving at `velocity_m_s` (its centre's, m/s).
    pub fn moving(self, velocity_m_s: Vector3<f64>) -> Self {
        Self {
            velocity_m_s: Some(velocity_m_s),
            ..self
        }
    }

    /// The same box, declaring how it can move.
    pub fn bounded(self, bounds: MotionBounds) -> Self {
        Self { bounds, ..self }
    }

    pub fn bounding_sphere(&self) -> (Point3<f64>, f64) {
        (
            Point3::from(self.world_from_box.translation.vector),
            self.half_extents_m.norm() + self.margin_m,
        )
    }

    /// Exact proximity of the robot capsule `c` (shape 1) to this box grown by its margin: the
    /// grown box is the box's Minkowski sum with a ball, so its distance is the box's from the
    /// capsule grown by the same ball. The witness on the robot stays on the robot's surface.
    fn proximity(&self, c: &Capsule, prediction_m: f64) -> Option<Proximity> {
        if self.margin_m == 0.0 {
            return capsule_box(c, self, prediction_m);
        }
        let grown = Capsule {
            radius: c.radius + self.margin_m,
            ..*c
        };
        let p = capsule_box(&grown, self, prediction_m)?;
        let shift = p.normal.into_inner() * self.margin_m;
        Some(Proximity {
            point1: p.point1 - shift,
            point2: p.point2 - shift,
            ..p
        })
    }
}

/// A shape of the world: the fixed environment's boxes and a request's obstacles, which are
/// boxes or capsules (a forearm, a hand).
#[derive(Debug, Clone, PartialEq)]
pub enum WorldShape {
    Box(BoxShape),
    Capsule {
        id: String,
        capsule: Capsule,
        /// The velocity of each end, a and b (m/s), when it moves ([`WorldShape::swept`]);
        /// None: fixed.
        velocity_m_s: Option<[Vector3<f64>; 2]>,
        /// What a moving capsule declares of how it can move (SAFE-14); none: the defaults.
        bounds: MotionBounds,
    },
}

/// The shapes among `shapes` that do not move (those without a velocity).
pub fn fixed_shapes(shapes: &[WorldShape]) -> Vec<WorldShape> {
    shapes.iter().filter(|o| !o.is_moving()).cloned().collect()
}

impl WorldShape {
    pub fn id(&self) -> &str {
        match self {
            Self::Box(b) => &b.id,
            Self::Capsule { id, .. } => id,
        }
    }

    pub fn bounding_sphere(&self) -> (Point3<f64>, f64) {
        match self {
            Self::Box(b) => b.bounding_sphere(),
            Self::Capsule { capsule, .. } => capsule.bounding_sphere(),
        }
    }

    /// A cheap lower bound on the distance from the robot capsule `c` beside the bounding
    /// spheres' (the caller has those): a box's face slabs, tight above a wide box such as the
    /// table; none for a capsule.
    pub fn slab_lower_bound(&self, c: &Capsule) -> f64 {
        match self {
            Self::Box(b) => capsule_box_lower_bound(c, b) - b.margin_m,
            Self::Capsule { .. } => f64::NEG_INFINITY,
        }
    }

    /// Whether the shape moves (it carries a velocity, possibly zero: a person standing still).
    pub fn is_moving(&self) -> bool {
        self.speed_m_s().is_some()
    }

    /// The fastest measured speed of any point of a moving shape (a box its centre's, a
    /// capsule its faster end's: its points move no faster); None for a fixed one.
    pub fn speed_m_s(&self) -> Option<f64> {
        match self {
            Self::Box(b) => b.velocity_m_s.map(|v| v.norm()),
            Self::Capsule { velocity_m_s, .. } => {
                velocity_m_s.map(|[va, vb]| va.norm().max(vb.norm()))
            }
        }
    }

    /// Exact proximity of the robot capsule `c` (shape 1) to this shape (shape 2), or `None`
    /// when farther apart than `prediction_m`.
    pub fn proximity(&self, c: &Capsule, prediction_m: f64) -> Option<Proximity> {
        match self {
            Self::Box(b) => b.proximity(c, prediction_m),
            Self::Capsule { capsule, .. } => capsule_capsule(c, capsule, prediction_m),
        }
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

/// Lower bound on the capsule–box distance from the box's face normals (separating slabs):
/// tight for a capsule above a wide box such as the table, where the sphere bound is useless.
pub fn capsule_box_lower_bound(c: &Capsule, b: &BoxShape) -> f64 {
    let a = b.world_from_box.inverse_transform_point(&c.a);
    let e = b.world_from_box.inverse_transform_point(&c.b);
    let mut gap = f64::NEG_INFINITY;
    for k in 0..3 {
        let (lo, hi) = (a[k].min(e[k]), a[k].max(e[k]));
        let h = b.half_extents_m[k];
        gap = gap.max(lo - h).max(-h - hi);
    }
    gap - c.radius
}

/// Closest points of segments p1–q1 and p2–q2 (Ericson, Real-Time Collision Detection 5.1.9).
pub fn closest_points_segments(
    p1: &Point3<f64>,
    q1: &Point3<f64>,
    p2: &Point3<f64>,
    q2: &Point3<f64>,
) -> (Point3<f64>, Point3<f64>) {
    const EPS: f64 = 1e-14;
    let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
    let (a, e, f) = (d1.norm_squared(), d2.norm_squared(), d2.dot(&r));
    let (s, t) = if a <= EPS && e <= EPS {
        (0.0, 0.0)
    } else if a <= EPS {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if e <= EPS {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s = if denom > EPS {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    (p1 + d1 * s, p2 + d2 * t)
}

/// Capsule–capsule proximity, or `None` when they are farther apart than `prediction_m`.
/// Closed form from the segments' closest points; parry only when the segments cross (the
/// normal is then undefined by the segments alone).
pub fn capsule_capsule(c1: &Capsule, c2: &Capsule, prediction_m: f64) -> Option<Proximity> {
    let (s1, s2) = closest_points_segments(&c1.a, &c1.b, &c2.a, &c2.b);
    let gap = s2 - s1;
    let axis_distance = gap.norm();
    let distance_m = axis_distance - c1.radius - c2.radius;
    if distance_m > prediction_m {
        return None;
    }
    if axis_distance < 1e-9 {
        return query::contact(
            &Pose::IDENTITY,
            &c1.to_parry(),
            &Pose::IDENTITY,
            &c2.to_parry(),
            prediction_m,
        )
        .ok()
        .flatten()
        .map(from_contact);
    }
    let normal = Unit::new_unchecked(gap / axis_distance);
    Some(Proximity {
        distance_m,
        point1: s1 + normal.into_inner() * c1.radius,
        point2: s2 - normal.into_inner() * c2.radius,
        normal,
    })
}

/// Closest point of the segment a–b to the axis-aligned box [−h, h] (box frame) and the
/// squared distance. f(t) = Σ_k max(0, |a_k + t d_k| − h_k)² is convex and piecewise quadratic
/// in t; it is minimised exactly on each piece between the breakpoints |a_k + t d_k| = h_k.
fn segment_aabb(a: &Vector3<f64>, d: &Vector3<f64>, h: &Vector3<f64>) -> (f64, f64) {
    let mut cuts = [0.0; 8];
    let mut n = 0;
    cuts[n] = 0.0;
    n += 1;
    for k in 0..3 {
        if d[k].abs() > 1e-15 {
            for s in [h[k], -h[k]] {
                let t = (s - a[k]) / d[k];
                if t > 0.0 && t < 1.0 {
                    cuts[n] = t;
                    n += 1;
                }
            }
        }
    }
    cuts[n] = 1.0;
    n += 1;
    let cuts = &mut cuts[..n];
    cuts.sort_unstable_by(f64::total_cmp);
    let f = |t: f64| -> f64 {
        (0..3)
            .map(|k| {
                let excess = (a[k] + t * d[k]).abs() - h[k];
                if excess > 0.0 { excess * excess } else { 0.0 }
            })
            .sum()
    };
    let (mut best_t, mut best_f) = (0.0, f(0.0));
    for w in cuts.windows(2) {
        let (t0, t1) = (w[0], w[1]);
        let mid = 0.5 * (t0 + t1);
        // on this piece each axis is either inside (no term) or beyond one face (a quadratic)
        let (mut qa, mut qb) = (0.0, 0.0);
        for k in 0..3 {
            let p = a[k] + mid * d[k];
            if p.abs() > h[k] {
                let face = h[k].copysign(p);
                qa += d[k] * d[k];
                qb += d[k] * (a[k] - face);
            }
        }
        let t = if qa > 1e-18 {
            (-qb / qa).clamp(t0, t1)
        } else {
            t0
        };
        for cand in [t, t1] {
            let v = f(cand);
            if v < best_f {
                best_f = v;
                best_t = cand;
            }
        }
    }
    (best_t, best_f)
}

/// Capsule–box proximity, or `None` when they are farther apart than `prediction_m`.
/// Exact closed form while the capsule's segment is outside the box; parry's contact query
/// (penetration depth, EPA) when the segment touches or enters it.
pub fn capsule_box(c: &Capsule, b: &BoxShape, prediction_m: f64) -> Option<Proximity> {
    let a = b.world_from_box.inverse_transform_point(&c.a).coords;
    let e = b.world_from_box.inverse_transform_point(&c.b).coords;
    let d = e - a;
    let (t, dist2) = segment_aabb(&a, &d, &b.half_extents_m);
    let axis_distance = dist2.sqrt();
    if axis_distance - c.radius > prediction_m {
        return None;
    }
    if axis_distance < 1e-9 {
        return query::contact(
            &Pose::IDENTITY,
            &c.to_parry(),
            &b.pose,
            &b.cuboid,
            prediction_m,
        )
        .ok()
        .flatten()
        .map(from_contact);
    }
    let on_segment = a + d * t;
    let on_box = on_segment.zip_map(&b.half_extents_m, |p, h| p.clamp(-h, h));
    let to_box = b.world_from_box.rotation * ((on_box - on_segment) / axis_distance);
    let normal = Unit::new_unchecked(to_box);
    let point2 = b.world_from_box * Point3::from(on_box);
    Some(Proximity {
        distance_m: axis_distance - c.radius,
        point1: point2 - to_box * (axis_distance - c.radius),
        point2,
        normal,
    })
}

/// A box pose from a centre and a (w, x, y, z) quaternion.
pub fn box_pose(center: [f64; 3], quat_wxyz: [f64; 4]) -> Isometry3<f64> {
    let [w, x, y, z] = quat_wxyz;
    Isometry3::from_parts(
        nalgebra::Translation3::new(center[0], center[1], center[2]),
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn cap(a: [f64; 3], b: [f64; 3], r: f64) -> Capsule {
        Capsule {
            a: a.into(),
            b: b.into(),
            radius: r,
        }
    }

    #[test]
    fn parallel_capsules_distance_is_gap_minus_radii() {
        let p = capsule_capsule(
            &cap([0., 0., 0.], [1., 0., 0.], 0.1),
            &cap([0., 0.5, 0.], [1., 0.5, 0.], 0.05),
            1.0,
        )
        .expect("within prediction");
        assert_relative_eq!(p.distance_m, 0.35, epsilon = 1e-9);
        assert_relative_eq!(p.normal.y, 1.0, epsilon = 1e-9);
    }

    #[test]
    fn capsule_over_box_distance_and_penetration() {
        let table = BoxShape::new(
            "t".into(),
            Isometry3::translation(0., 0., -0.5),
            Vector3::new(1., 1., 0.5),
        );
        let above =
            capsule_box(&cap([0., 0., 0.3], [0.2, 0., 0.3], 0.1), &table, 1.0).expect("near");
        assert_relative_eq!(above.distance_m, 0.2, epsilon = 1e-9);
        assert_relative_eq!(above.normal.z, -1.0, epsilon = 1e-9);
        assert_relative_eq!(above.point2.z, 0.0, epsilon = 1e-9);
        let inside =
            capsule_box(&cap([0., 0., 0.05], [0.2, 0., 0.05], 0.1), &table, 1.0).expect("overlap");
        assert_relative_eq!(inside.distance_m, -0.05, epsilon = 1e-9);
        assert!(capsule_box(&cap([0., 0., 3.], [0., 0., 4.], 0.1), &table, 1.0).is_none());
    }

    proptest::proptest! {
        /// The closed forms agree with parry: never farther than parry's answer (GJK converges
        /// from above, our witnesses are real points so ours is not below the true distance)
        /// and within its tolerance; witnesses are valid; the slab bound is a lower bound.
        #[test]
        fn closed_form_matches_parry(v in proptest::array::uniform12(-0.5f64..0.5), r in 0.01f64..0.1) {
            let c1 = cap([v[0], v[1], v[2]], [v[3], v[4], v[5]], r);
            let c2 = cap([v[6], v[7], v[8]], [v[9], v[10], v[11]], 0.05);
            let ours = capsule_capsule(&c1, &c2, 10.0).expect("within prediction");
            let parry = query::contact(&Pose::IDENTITY, &c1.to_parry(), &Pose::IDENTITY, &c2.to_parry(), 10.0)
                .expect("supported").expect("within prediction");
            let gap = ours.distance_m - parry.dist;
            proptest::prop_assert!((-1e-4..=1e-9).contains(&gap), "{} vs {}", ours.distance_m, parry.dist);
            let b = BoxShape::new("b".into(), Isometry3::new(Vector3::new(v[0], v[4], v[8]), Vector3::new(v[1], v[5], v[9])), Vector3::new(0.1, 0.2, 0.05));
            let ours = capsule_box(&c1, &b, 10.0).expect("within prediction");
            let parry = query::contact(&Pose::IDENTITY, &c1.to_parry(), &b.pose, &b.cuboid, 10.0)
                .expect("supported").expect("within prediction");
            let gap = ours.distance_m - parry.dist;
            proptest::prop_assert!((-1e-4..=1e-9).contains(&gap), "box: {} vs {}", ours.distance_m, parry.dist);
            if ours.distance_m > 1e-6 {
                // witnesses may differ from parry's where closest points are not unique: check
                // that ours lie on the box and on the capsule surface, a distance apart
                let local = b.world_from_box.inverse_transform_point(&ours.point2);
                proptest::prop_assert!((0..3).all(|k| local[k].abs() <= b.half_extents_m[k] + 1e-9));
                let (on_axis, _) = closest_points_segments(&c1.a, &c1.b, &ours.point1, &ours.point1);
                proptest::prop_assert!(((ours.point1 - on_axis).norm() - c1.radius).abs() < 1e-9);
                proptest::prop_assert!(((ours.point2 - ours.point1).norm() - ours.distance_m).abs() < 1e-9);
            }
            proptest::prop_assert!(capsule_box_lower_bound(&c1, &b) <= ours.distance_m + 1e-9);
        }
    }

    #[test]
    fn rotated_box_uses_its_orientation() {
        let rot = Isometry3::new(
            Vector3::zeros(),
            Vector3::new(0., 0., std::f64::consts::FRAC_PI_4),
        );
        let b = BoxShape::new("r".into(), rot, Vector3::new(0.1, 0.1, 0.1));
        // the box's corner points along +x after a 45° yaw: sqrt(2) * 0.1 from the centre
        let p = capsule_box(&cap([1., 0., 0.], [1., 0., 0.], 0.0), &b, 2.0).expect("near");
        assert_relative_eq!(p.distance_m, 1.0 - 0.1 * 2f64.sqrt(), epsilon = 1e-9);
    }
}
