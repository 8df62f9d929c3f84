//! Obstacles a request adds to the fixed environment (table and mount are always present).
//!
//! [`Obstacle`] is the library's obstacle: an id, a [`Shape`] of one kind holding only that
//! kind's fields (moving or not), and a moving obstacle's declared bounds. [`ObstacleRecord`] is
//! its flat form on the wire (the JSON request, `scene.proto`, the registry's state file): a
//! `kind` and every kind's fields as options. [`ObstacleRecord::typed`] turns a record into an
//! obstacle, refusing a field of the other kind or a missing one; [`Obstacle::shape`] checks
//! every value against its range and gives the collision shape. Each error names the field.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::geometry::{BoxShape, Capsule, WorldShape, box_pose};
use crate::motion::{MAX_ACCEL_M_S2, MotionBounds, check_measured_speed};

/// Most obstacles one scene may hold.
pub const MAX_OBSTACLES: usize = 256;
/// How far a quaternion's norm may be from 1.
pub const QUAT_NORM_TOLERANCE: f64 = 1e-6;
/// Largest half-extent of a box and radius of a capsule (m): bigger shapes make the exact
/// distance queries fail.
pub const MAX_HALF_EXTENT_M: f64 = 100.0;
/// Largest |coordinate| of a box centre or a capsule end (m).
pub const MAX_ABS_CENTER_M: f64 = 1000.0;
/// Largest speed a moving obstacle may declare (m/s): beyond any person's hand.
pub const MAX_SPEED_M_S: f64 = 10.0;
/// The obstacle kinds.
pub const KINDS: [&str; 2] = ["box", "capsule"];

const IDENTITY_QUAT: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

/// An obstacle's shape in the world frame, of one kind, and how it moves (measured with its
/// pose; `None`: it stands still).
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A box: its centre, half-extents and orientation (absent: the identity, as sent); a
    /// moving one gives its centre's velocity.
    Box {
        center_m: [f64; 3],
        half_extents_m: [f64; 3],
        quat_wxyz: Option<[f64; 4]>,
        velocity_m_s: Option<[f64; 3]>,
    },
    /// A capsule: the segment a–b swept by a ball (e.g. a forearm); a moving one gives each
    /// end's velocity, a's then b's.
    Capsule {
        a_m: [f64; 3],
        b_m: [f64; 3],
        radius_m: f64,
        velocity_m_s: Option<[[f64; 3]; 2]>,
    },
}

impl Shape {
    fn kind(&self) -> &'static str {
        match self {
            Self::Box { .. } => "box",
            Self::Capsule { .. } => "capsule",
        }
    }
}

/// An obstacle: its id, its shape, and a moving obstacle's declared bounds on the speed and
/// the acceleration of any of its points (m/s in [0, 10], m/s² in [0, 100]; absent: the
/// request's `obstacle_speed_m_s` / `obstacle_accel_m_s2`, SAFE-14, [`crate::motion`]). The
/// corrector plans against where a moving one can be ([`WorldShape::swept`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ObstacleRecord", into = "ObstacleRecord")]
pub struct Obstacle {
    pub id: String,
    pub shape: Shape,
    pub max_speed_m_s: Option<f64>,
    pub max_accel_m_s2: Option<f64>,
}

impl Obstacle {
    /// A box obstacle that stands still.
    pub fn cuboid(
        id: &str,
        center_m: [f64; 3],
        half_extents_m: [f64; 3],
        quat_wxyz: [f64; 4],
    ) -> Self {
        Self::new(
            id,
            Shape::Box {
                center_m,
                half_extents_m,
                quat_wxyz: Some(quat_wxyz),
                velocity_m_s: None,
            },
        )
    }

    /// A capsule obstacle that stands still.
    pub fn capsule(id: &str, a_m: [f64; 3], b_m: [f64; 3], radius_m: f64) -> Self {
        Self::new(
            id,
            Shape::Capsule {
                a_m,
                b_m,
                radius_m,
                velocity_m_s: None,
            },
        )
    }

    /// An obstacle of `shape` with no declared bounds.
    pub fn new(id: &str, shape: Shape) -> Self {
        Self {
            id: id.to_owned(),
            shape,
            max_speed_m_s: None,
            max_accel_m_s2: None,
        }
    }

    /// Validate and turn into a collision shape; errors name `scene.obstacles[i].field`.
    pub fn to_shape(&self, index: usize) -> Result<WorldShape> {
        self.shape(&format!("scene.obstacles[{index}]"))
    }

    /// Every field inside its range; errors name `<prefix>.field`.
    pub fn check(&self, prefix: &str) -> Result<()> {
        self.shape(prefix).map(|_| ())
    }

    /// The validated collision shape; errors name `<prefix>.field`.
    pub fn shape(&self, prefix: &str) -> Result<WorldShape> {
        let f = Fields {
            prefix,
            kind: self.shape.kind(),
        };
        if self.id.is_empty() || self.id.len() > 128 {
            return Err(Error::invalid(f.name("id"), "must be 1 to 128 characters"));
        }
        let bounds = self.bounds(&f)?;
        let shape = self.geometry(&f)?;
        if !bounds.is_empty() && !shape.is_moving() {
            let name = if self.max_speed_m_s.is_some() {
                "max_speed_m_s"
            } else {
                "max_accel_m_s2"
            };
            return Err(Error::invalid(
                f.name(name),
                "only for a moving obstacle (one with a velocity); one without stands still",
            ));
        }
        let shape = shape.bounded(bounds);
        if let Some(max) = bounds.max_speed_m_s {
            check_measured_speed(&shape, max, prefix, "its max_speed_m_s")?;
        }
        Ok(shape)
    }

    /// The declared motion bounds, each inside its range.
    fn bounds(&self, f: &Fields) -> Result<MotionBounds> {
        let bound = |name: &str, v: Option<f64>, max: f64, unit: &str| -> Result<Option<f64>> {
            match v {
                Some(x) if !(x.is_finite() && (0.0..=max).contains(&x)) => Err(Error::invalid(
                    f.name(name),
                    format!("must be in [0, {max}] {unit}, got {x}"),
                )),
                _ => Ok(v),
            }
        };
        Ok(MotionBounds {
            max_speed_m_s: bound("max_speed_m_s", self.max_speed_m_s, MAX_SPEED_M_S, "m/s")?,
            max_accel_m_s2: bound(
                "max_accel_m_s2",
                self.max_accel_m_s2,
                MAX_ACCEL_M_S2,
                "m/s^2",
            )?,
        })
    }

    /// The shape and its measured velocity, without the declared bounds.
    fn geometry(&self, f: &Fields) -> Result<WorldShape> {
        match &self.shape {
            Shape::Box {
                center_m,
                half_extents_m,
                quat_wxyz,
                velocity_m_s,
            } => {
                let center = f.point("center_m", *center_m)?;
                for (i, h) in half_extents_m.iter().enumerate() {
                    f.size("half_extents_m", Some(i), *h)?;
                }
                let quat = f.unit_quaternion("quat_wxyz", quat_wxyz.unwrap_or(IDENTITY_QUAT))?;
                let shape = BoxShape::new(
                    self.id.clone(),
                    box_pose(center, quat),
                    (*half_extents_m).into(),
                );
                Ok(WorldShape::Box(
                    match f.velocity("velocity_m_s", *velocity_m_s)? {
                        Some(v) => shape.moving(v),
                        None => shape,
                    },
                ))
            }
            Shape::Capsule {
                a_m,
                b_m,
                radius_m,
                velocity_m_s,
            } => {
                let (a, b) = (f.point("a_m", *a_m)?, f.point("b_m", *b_m)?);
                let radius = f.size("radius_m", None, *radius_m)?;
                let velocity_m_s = match velocity_m_s {
                    Some([va, vb]) => Some([
                        f.velocity("a_velocity_m_s", Some(*va))?.expect("given"),
                        f.velocity("b_velocity_m_s", Some(*vb))?.expect("given"),
                    ]),
                    None => None,
                };
                Ok(WorldShape::Capsule {
                    id: self.id.clone(),
                    capsule: Capsule {
                        a: a.into(),
                        b: b.into(),
                        radius,
                    },
                    velocity_m_s,
                    bounds: MotionBounds::default(),
                })
            }
        }
    }
}

/// An obstacle in its flat wire form: `kind` ("box", also when absent, or "capsule") and the
/// fields of every kind, those of the other kind absent: a box's `center_m`, `half_extents_m`,
/// `quat_wxyz` (absent: identity) and `velocity_m_s`; a capsule's `a_m`, `b_m`, `radius_m` and
/// `a_velocity_m_s` with `b_velocity_m_s`; either's `max_speed_m_s` and `max_accel_m_s2`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleRecord {
    pub id: String,
    #[serde(default = "box_kind")]
    pub kind: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center_m: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_extents_m: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quat_wxyz: Option<[f64; 4]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_m: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b_m: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_m_s: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_velocity_m_s: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b_velocity_m_s: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_speed_m_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_accel_m_s2: Option<f64>,
}

fn box_kind() -> String {
    "box".to_owned()
}

impl ObstacleRecord {
    /// The obstacle this record describes: its kind known, every field of that kind it needs
    /// present, none of the other kind's; errors name `<prefix>.field`. The values are checked
    /// by [`Obstacle::shape`].
    pub fn typed(&self, prefix: &str) -> Result<Obstacle> {
        let kind = match self.kind.as_str() {
            k @ ("box" | "capsule") => k,
            other => {
                return Err(Error::invalid(
                    format!("{prefix}.kind"),
                    format!("unknown kind {:?}; valid: {KINDS:?}", truncated(other)),
                ));
            }
        };
        let f = Fields { prefix, kind };
        let shape = if kind == "box" {
            f.absent("a_m", self.a_m.is_some())?;
            f.absent("b_m", self.b_m.is_some())?;
            f.absent("radius_m", self.radius_m.is_some())?;
            f.absent("a_velocity_m_s", self.a_velocity_m_s.is_some())?;
            f.absent("b_velocity_m_s", self.b_velocity_m_s.is_some())?;
            Shape::Box {
                center_m: f.required("center_m", self.center_m)?,
                half_extents_m: f.required("half_extents_m", self.half_extents_m)?,
                quat_wxyz: self.quat_wxyz,
                velocity_m_s: self.velocity_m_s,
            }
        } else {
            f.absent("center_m", self.center_m.is_some())?;
            f.absent("half_extents_m", self.half_extents_m.is_some())?;
            f.absent("quat_wxyz", self.quat_wxyz.is_some())?;
            f.absent("velocity_m_s", self.velocity_m_s.is_some())?;
            let both = "(a moving capsule gives both ends')";
            let velocity_m_s = match (self.a_velocity_m_s, self.b_velocity_m_s) {
                (Some(va), Some(vb)) => Some([va, vb]),
                (None, None) => None,
                (None, Some(_)) => {
                    return Err(Error::invalid(
                        f.name("a_velocity_m_s"),
                        format!("required with b_velocity_m_s {both}"),
                    ));
                }
                (Some(_), None) => {
                    return Err(Error::invalid(
                        f.name("b_velocity_m_s"),
                        format!("required with a_velocity_m_s {both}"),
                    ));
                }
            };
            Shape::Capsule {
                a_m: f.required("a_m", self.a_m)?,
                b_m: f.required("b_m", self.b_m)?,
                radius_m: f.required("radius_m", self.radius_m)?,
                velocity_m_s,
            }
        };
        Ok(Obstacle {
            id: self.id.clone(),
            shape,
            max_speed_m_s: self.max_speed_m_s,
            max_accel_m_s2: self.max_accel_m_s2,
        })
    }
}

impl From<Obstacle> for ObstacleRecord {
    fn from(o: Obstacle) -> Self {
        let mut r = Self {
            id: o.id,
            kind: o.shape.kind().to_owned(),
            center_m: None,
            half_extents_m: None,
            quat_wxyz: None,
            a_m: None,
            b_m: None,
            radius_m: None,
            velocity_m_s: None,
            a_velocity_m_s: None,
            b_velocity_m_s: None,
            max_speed_m_s: o.max_speed_m_s,
            max_accel_m_s2: o.max_accel_m_s2,
        };
        match o.shape {
            Shape::Box {
                center_m,
                half_extents_m,
                quat_wxyz,
                velocity_m_s,
            } => {
                r.center_m = Some(center_m);
                r.half_extents_m = Some(half_extents_m);
                r.quat_wxyz = quat_wxyz;
                r.velocity_m_s = velocity_m_s;
            }
            Shape::Capsule {
                a_m,
                b_m,
                radius_m,
                velocity_m_s,
            } => {
                r.a_m = Some(a_m);
                r.b_m = Some(b_m);
                r.radius_m = Some(radius_m);
                r.a_velocity_m_s = velocity_m_s.map(|[a, _]| a);
                r.b_velocity_m_s = velocity_m_s.map(|[_, b]| b);
            }
        }
        r
    }
}

impl TryFrom<ObstacleRecord> for Obstacle {
    type Error = Error;

    fn try_from(r: ObstacleRecord) -> Result<Self> {
        r.typed("obstacle")
    }
}

/// The checks one obstacle's fields get, each error naming `<prefix>.<name>`.
struct Fields<'a> {
    prefix: &'a str,
    /// The obstacle's kind, for "required for a <kind>".
    kind: &'a str,
}

impl Fields<'_> {
    fn name(&self, name: &str) -> String {
        format!("{}.{name}", self.prefix)
    }

    /// A field this kind needs.
    fn required<T>(&self, name: &str, v: Option<T>) -> Result<T> {
        v.ok_or_else(|| Error::invalid(self.name(name), format!("required for a {}", self.kind)))
    }

    /// A field of the other kind, refused when `present`.
    fn absent(&self, name: &str, present: bool) -> Result<()> {
        if present {
            Err(Error::invalid(
                self.name(name),
                format!("is not a field of a {}", self.kind),
            ))
        } else {
            Ok(())
        }
    }

    /// A point whose every coordinate is finite and within [`MAX_ABS_CENTER_M`].
    fn point(&self, name: &str, v: [f64; 3]) -> Result<[f64; 3]> {
        match v
            .iter()
            .position(|x| !x.is_finite() || x.abs() > MAX_ABS_CENTER_M)
        {
            Some(i) => Err(Error::invalid(
                format!("{}[{i}]", self.name(name)),
                format!(
                    "must be in [-{MAX_ABS_CENTER_M}, {MAX_ABS_CENTER_M}] m, got {}",
                    v[i]
                ),
            )),
            None => Ok(v),
        }
    }

    /// A size in (0, [`MAX_HALF_EXTENT_M`]], field `name` (its element `index`).
    fn size(&self, name: &str, index: Option<usize>, v: f64) -> Result<f64> {
        if v.is_finite() && v > 0.0 && v <= MAX_HALF_EXTENT_M {
            return Ok(v);
        }
        let name = match index {
            Some(i) => format!("{}[{i}]", self.name(name)),
            None => self.name(name),
        };
        Err(Error::invalid(
            name,
            format!("must be in (0, {MAX_HALF_EXTENT_M}] m, got {v}"),
        ))
    }

    /// A finite quaternion of norm 1 (within [`QUAT_NORM_TOLERANCE`]).
    fn unit_quaternion(&self, name: &str, q: [f64; 4]) -> Result<[f64; 4]> {
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(
                format!("{}[{i}]", self.name(name)),
                "must be finite",
            ));
        }
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > QUAT_NORM_TOLERANCE {
            return Err(Error::invalid(
                self.name(name),
                format!("must be a unit quaternion, norm is {norm}"),
            ));
        }
        Ok(q)
    }

    /// A measured velocity, finite and at most [`MAX_SPEED_M_S`]; None when absent.
    fn velocity(&self, name: &str, v: Option<[f64; 3]>) -> Result<Option<Vector3<f64>>> {
        let Some(v) = v else { return Ok(None) };
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::invalid(
                format!("{}[{i}]", self.name(name)),
                "must be finite",
            ));
        }
        let v = Vector3::from(v);
        if v.norm() > MAX_SPEED_M_S {
            return Err(Error::invalid(
                self.name(name),
                format!(
                    "a speed of at most {MAX_SPEED_M_S} m/s, got {} m/s",
                    v.norm()
                ),
            ));
        }
        Ok(Some(v))
    }
}

/// At most 32 characters of a value that goes back into an error message.
fn truncated(s: &str) -> String {
    match s.char_indices().nth(32) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s.to_owned(),
    }
}

/// The obstacles of one world.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scene {
    pub obstacles: Vec<Obstacle>,
}

impl Scene {
    /// Validate every obstacle (unique ids, finite, positive sizes, unit quaternions) into
    /// collision shapes.
    pub fn to_shapes(&self) -> Result<Vec<WorldShape>> {
        check_count(self.obstacles.len())?;
        let mut seen = std::collections::HashSet::new();
        self.obstacles
            .iter()
            .enumerate()
            .map(|(i, o)| {
                if !seen.insert(o.id.as_str()) {
                    return Err(Error::invalid(
                        format!("scene.obstacles[{i}].id"),
                        format!("duplicate id {:?}", o.id),
                    ));
                }
                o.to_shape(i)
            })
            .collect()
    }
}

fn check_count(n: usize) -> Result<()> {
    if n > MAX_OBSTACLES {
        return Err(Error::invalid(
            "scene.obstacles",
            format!("at most {MAX_OBSTACLES} obstacles, got {n}"),
        ));
    }
    Ok(())
}

/// A scene in its wire form (the JSON request's `scene`): records, each made an obstacle by
/// [`SceneRecord::typed`], naming `scene.obstacles[i].field`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneRecord {
    #[serde(default)]
    pub obstacles: Vec<ObstacleRecord>,
}

impl SceneRecord {
    /// The scene of typed obstacles (at most [`MAX_OBSTACLES`] records, each checked by
    /// [`ObstacleRecord::typed`]).
    pub fn typed(&self) -> Result<Scene> {
        check_count(self.obstacles.len())?;
        let obstacles = self
            .obstacles
            .iter()
            .enumerate()
            .map(|(i, r)| r.typed(&format!("scene.obstacles[{i}]")))
            .collect::<Result<_>>()?;
        Ok(Scene { obstacles })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn record(json: serde_json::Value) -> ObstacleRecord {
        serde_json::from_value(json).unwrap()
    }

    fn refused(json: serde_json::Value) -> String {
        match record(json).typed("o") {
            Err(Error::Invalid { field, .. }) => field,
            other => panic!("not refused: {other:?}"),
        }
    }

    /// A record of each kind is its kind's shape, moving or not, and comes back as sent
    /// (a box without an orientation keeps none: the identity).
    #[test]
    fn records_are_typed_by_kind_and_round_trip() {
        let cart = record(
            serde_json::json!({"id": "cart", "center_m": [0.1, 0.0, 0.9],
            "half_extents_m": [0.05, 0.05, 0.05], "velocity_m_s": [0.0, 0.2, 0.0]}),
        );
        let hand = record(serde_json::json!({"id": "hand", "kind": "capsule",
            "a_m": [0.0, 0.0, 1.0], "b_m": [0.1, 0.0, 1.0], "radius_m": 0.04,
            "a_velocity_m_s": [0.1, 0.0, 0.0], "b_velocity_m_s": [0.2, 0.0, 0.0],
            "max_speed_m_s": 0.5}));
        let typed = cart.typed("o").unwrap();
        assert!(matches!(
            typed.shape,
            Shape::Box {
                quat_wxyz: None,
                velocity_m_s: Some(_),
                ..
            }
        ));
        assert!(typed.shape("o").unwrap().is_moving());
        assert_eq!(ObstacleRecord::from(typed), cart);
        let typed = hand.typed("o").unwrap();
        assert!(matches!(
            typed.shape,
            Shape::Capsule {
                velocity_m_s: Some([[0.1, 0.0, 0.0], [0.2, 0.0, 0.0]]),
                ..
            }
        ));
        assert_eq!(ObstacleRecord::from(typed.clone()), hand);
        // the registry's state file: the record's JSON
        let json = serde_json::to_string(&typed).unwrap();
        assert_eq!(serde_json::from_str::<Obstacle>(&json).unwrap(), typed);
    }

    /// A field of the other kind, a field the kind needs, one end's velocity alone and an
    /// unknown kind are refused naming the field; so is a record of the JSON form with one.
    #[test]
    fn a_record_that_is_no_obstacle_of_its_kind_is_refused_naming_the_field() {
        let capsule = serde_json::json!({"id": "c", "kind": "capsule",
            "a_m": [0.0, 0.0, 1.0], "b_m": [0.1, 0.0, 1.0], "radius_m": 0.04});
        let with = |k: &str, v: serde_json::Value| {
            let mut o = capsule.clone();
            o[k] = v;
            o
        };
        assert_eq!(
            refused(with("center_m", serde_json::json!([0.0, 0.0, 0.0]))),
            "o.center_m"
        );
        assert_eq!(refused(with("kind", serde_json::json!("sphere"))), "o.kind");
        assert_eq!(
            refused(with("a_velocity_m_s", serde_json::json!([0.1, 0.0, 0.0]))),
            "o.b_velocity_m_s"
        );
        let mut no_radius = capsule.clone();
        no_radius.as_object_mut().unwrap().remove("radius_m");
        assert_eq!(refused(no_radius), "o.radius_m");
        assert_eq!(
            refused(serde_json::json!({"id": "b", "half_extents_m": [0.1, 0.1, 0.1]})),
            "o.center_m"
        );
        assert_eq!(
            refused(
                serde_json::json!({"id": "b", "center_m": [0.0, 0.0, 0.0], "half_extents_m": [0.1, 0.1, 0.1],
                "radius_m": 0.1})
            ),
            "o.radius_m"
        );
        let scene: SceneRecord = serde_json::from_value(
            serde_json::json!({"obstacles": [capsule, with("quat_wxyz", serde_json::json!([1, 0, 0, 0]))]}),
        )
        .unwrap();
        match scene.typed() {
            Err(Error::Invalid { field, .. }) => assert_eq!(field, "scene.obstacles[1].quat_wxyz"),
            other => panic!("not refused: {other:?}"),
        }
    }
}
