//! Obstacles a request adds to the fixed environment (table and mount are always present).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::geometry::{BoxShape, Capsule, WorldShape};
use crate::model::box_pose;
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

/// An obstacle in the world frame: a box (`center_m`, `half_extents_m`, `quat_wxyz`) or a
/// capsule (`a_m`, `b_m`, `radius_m`: the segment a–b swept by a ball, e.g. a forearm). A field
/// of the other kind must be absent. An obstacle that moves says how fast, as measured with its
/// pose: a box its centre's `velocity_m_s`, a capsule each end's (`a_velocity_m_s`,
/// `b_velocity_m_s`); the corrector then plans against where it can be ([`WorldShape::swept`]).
/// Without a velocity it stands still.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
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
    /// A moving obstacle's bound on the speed of any of its points (m/s, in [0, 10]); absent:
    /// the request's `obstacle_speed_m_s` (SAFE-14, [`crate::motion`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_speed_m_s: Option<f64>,
    /// A moving obstacle's bound on the acceleration of any of its points (m/s², in [0, 100]);
    /// absent: the request's `obstacle_accel_m_s2`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_accel_m_s2: Option<f64>,
}

fn box_kind() -> String {
    "box".to_owned()
}

const IDENTITY_QUAT: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

impl Obstacle {
    /// A box obstacle.
    pub fn cuboid(
        id: &str,
        center_m: [f64; 3],
        half_extents_m: [f64; 3],
        quat_wxyz: [f64; 4],
    ) -> Self {
        Self {
            id: id.to_owned(),
            kind: box_kind(),
            center_m: Some(center_m),
            half_extents_m: Some(half_extents_m),
            quat_wxyz: Some(quat_wxyz),
            a_m: None,
            b_m: None,
            radius_m: None,
            velocity_m_s: None,
            a_velocity_m_s: None,
            b_velocity_m_s: None,
            max_speed_m_s: None,
            max_accel_m_s2: None,
        }
    }

    /// A capsule obstacle.
    pub fn capsule(id: &str, a_m: [f64; 3], b_m: [f64; 3], radius_m: f64) -> Self {
        Self {
            id: id.to_owned(),
            kind: "capsule".to_owned(),
            center_m: None,
            half_extents_m: None,
            quat_wxyz: None,
            a_m: Some(a_m),
            b_m: Some(b_m),
            radius_m: Some(radius_m),
            velocity_m_s: None,
            a_velocity_m_s: None,
            b_velocity_m_s: None,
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
        let field = |f: &str| format!("{prefix}.{f}");
        if self.id.is_empty() || self.id.len() > 128 {
            return Err(Error::invalid(field("id"), "must be 1 to 128 characters"));
        }
        let bounds = self.bounds(&field)?;
        let shape = self.geometry(&field)?;
        if !bounds.is_empty() && !shape.is_moving() {
            let name = if self.max_speed_m_s.is_some() {
                "max_speed_m_s"
            } else {
                "max_accel_m_s2"
            };
            return Err(Error::invalid(
                field(name),
                "only for a moving obstacle (one with a velocity); one without stands still",
            ));
        }
        let shape = shape.bounded(bounds);
        if let Some(max) = bounds.max_speed_m_s {
            check_measured_speed(&shape, max, prefix, "its max_speed_m_s")?;
        }
        Ok(shape)
    }

    /// The declared motion bounds, each inside its range; errors name `field(..)`.
    fn bounds(&self, field: &dyn Fn(&str) -> String) -> Result<MotionBounds> {
        let bound = |name: &str, v: Option<f64>, max: f64, unit: &str| -> Result<Option<f64>> {
            match v {
                Some(x) if !(x.is_finite() && (0.0..=max).contains(&x)) => Err(Error::invalid(
                    field(name),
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
    fn geometry(&self, field: &dyn Fn(&str) -> String) -> Result<WorldShape> {
        let fields = Fields {
            field,
            kind: &self.kind,
        };
        match self.kind.as_str() {
            "box" => self.box_shape(&fields),
            "capsule" => self.capsule_shape(&fields),
            other => Err(Error::invalid(
                field("kind"),
                format!("unknown kind {:?}; valid: {KINDS:?}", truncated(other)),
            )),
        }
    }

    fn box_shape(&self, f: &Fields) -> Result<WorldShape> {
        f.absent("a_m", self.a_m.is_some())?;
        f.absent("b_m", self.b_m.is_some())?;
        f.absent("radius_m", self.radius_m.is_some())?;
        f.absent("a_velocity_m_s", self.a_velocity_m_s.is_some())?;
        f.absent("b_velocity_m_s", self.b_velocity_m_s.is_some())?;
        let center = f.point("center_m", self.center_m)?;
        let half = self
            .half_extents_m
            .ok_or_else(|| Error::invalid((f.field)("half_extents_m"), "required for a box"))?;
        for (i, h) in half.iter().enumerate() {
            f.size("half_extents_m", Some(i), *h)?;
        }
        let quat = self.quat_wxyz.unwrap_or(IDENTITY_QUAT);
        if let Some(i) = quat.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(
                format!("{}[{i}]", (f.field)("quat_wxyz")),
                "must be finite",
            ));
        }
        let norm = quat.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > QUAT_NORM_TOLERANCE {
            return Err(Error::invalid(
                (f.field)("quat_wxyz"),
                format!("must be a unit quaternion, norm is {norm}"),
            ));
        }
        let shape = BoxShape::new(self.id.clone(), box_pose(center, quat), half.into());
        Ok(WorldShape::Box(
            match f.velocity("velocity_m_s", self.velocity_m_s)? {
                Some(v) => shape.moving(v),
                None => shape,
            },
        ))
    }

    fn capsule_shape(&self, f: &Fields) -> Result<WorldShape> {
        f.absent("center_m", self.center_m.is_some())?;
        f.absent("half_extents_m", self.half_extents_m.is_some())?;
        f.absent("quat_wxyz", self.quat_wxyz.is_some())?;
        f.absent("velocity_m_s", self.velocity_m_s.is_some())?;
        let a = f.point("a_m", self.a_m)?;
        let b = f.point("b_m", self.b_m)?;
        let radius = self
            .radius_m
            .ok_or_else(|| Error::invalid((f.field)("radius_m"), "required for a capsule"))?;
        let radius = f.size("radius_m", None, radius)?;
        let both = "(a moving capsule gives both ends')";
        let velocity_m_s = match (
            f.velocity("a_velocity_m_s", self.a_velocity_m_s)?,
            f.velocity("b_velocity_m_s", self.b_velocity_m_s)?,
        ) {
            (Some(va), Some(vb)) => Some([va, vb]),
            (None, None) => None,
            (None, Some(_)) => {
                return Err(Error::invalid(
                    (f.field)("a_velocity_m_s"),
                    format!("required with b_velocity_m_s {both}"),
                ));
            }
            (Some(_), None) => {
                return Err(Error::invalid(
                    (f.field)("b_velocity_m_s"),
                    format!("required with a_velocity_m_s {both}"),
                ));
            }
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

/// The checks one obstacle's fields get, each error naming `field(name)`.
struct Fields<'a> {
    field: &'a dyn Fn(&str) -> String,
    /// The obstacle's kind, for "required for a <kind>".
    kind: &'a str,
}

impl Fields<'_> {
    /// A point whose every coordinate is finite and within [`MAX_ABS_CENTER_M`].
    fn point(&self, name: &str, v: Option<[f64; 3]>) -> Result<[f64; 3]> {
        let v = v.ok_or_else(|| {
            Error::invalid((self.field)(name), format!("required for a {}", self.kind))
        })?;
        match v
            .iter()
            .position(|x| !x.is_finite() || x.abs() > MAX_ABS_CENTER_M)
        {
            Some(i) => Err(Error::invalid(
                format!("{}[{i}]", (self.field)(name)),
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
            Some(i) => format!("{}[{i}]", (self.field)(name)),
            None => (self.field)(name),
        };
        Err(Error::invalid(
            name,
            format!("must be in (0, {MAX_HALF_EXTENT_M}] m, got {v}"),
        ))
    }

    /// A measured velocity, finite and at most [`MAX_SPEED_M_S`]; None when absent.
    fn velocity(&self, name: &str, v: Option<[f64; 3]>) -> Result<Option<Vector3<f64>>> {
        let Some(v) = v else { return Ok(None) };
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::invalid(
                format!("{}[{i}]", (self.field)(name)),
                "must be finite",
            ));
        }
        let v = Vector3::from(v);
        if v.norm() > MAX_SPEED_M_S {
            return Err(Error::invalid(
                (self.field)(name),
                format!(
                    "a speed of at most {MAX_SPEED_M_S} m/s, got {} m/s",
                    v.norm()
                ),
            ));
        }
        Ok(Some(v))
    }

    /// A field of the other kind, refused when `present`.
    fn absent(&self, name: &str, present: bool) -> Result<()> {
        if present {
            Err(Error::invalid(
                (self.field)(name),
                format!("is not a field of a {}", self.kind),
            ))
        } else {
            Ok(())
        }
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
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
}

impl Scene {
    /// Validate every obstacle (unique ids, finite, positive sizes, unit quaternions) into
    /// collision shapes.
    pub fn to_shapes(&self) -> Result<Vec<WorldShape>> {
        if self.obstacles.len() > MAX_OBSTACLES {
            return Err(Error::invalid(
                "scene.obstacles",
                format!(
                    "at most {MAX_OBSTACLES} obstacles, got {}",
                    self.obstacles.len()
                ),
            ));
        }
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
