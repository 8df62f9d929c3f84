//! Obstacles a request adds to the fixed environment (table and mount are always present).

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::geometry::BoxShape;
use crate::model::box_pose;

/// Most obstacles one scene may hold.
pub const MAX_OBSTACLES: usize = 256;
/// How far a quaternion's norm may be from 1.
pub const QUAT_NORM_TOLERANCE: f64 = 1e-6;
/// Largest half-extent of a box (m): bigger boxes make the exact distance queries fail.
pub const MAX_HALF_EXTENT_M: f64 = 100.0;
/// Largest |coordinate| of a box centre (m).
pub const MAX_ABS_CENTER_M: f64 = 1000.0;

/// A box obstacle in the world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    pub id: String,
    #[serde(default = "box_kind")]
    pub kind: String,
    pub center_m: [f64; 3],
    pub half_extents_m: [f64; 3],
    #[serde(default = "identity_quat")]
    pub quat_wxyz: [f64; 4],
}

fn box_kind() -> String {
    "box".to_owned()
}

fn identity_quat() -> [f64; 4] {
    [1.0, 0.0, 0.0, 0.0]
}

/// The obstacles of one world.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
}

impl Obstacle {
    /// Validate and turn into a collision box; errors name `scene.obstacles[i].field`.
    pub fn to_box(&self, index: usize) -> Result<BoxShape> {
        self.check(&format!("scene.obstacles[{index}]"))?;
        Ok(BoxShape::new(
            self.id.clone(),
            box_pose(self.center_m, self.quat_wxyz),
            self.half_extents_m.into(),
        ))
    }

    /// Every field inside its range; errors name `<prefix>.field`.
    pub fn check(&self, prefix: &str) -> Result<()> {
        let field = |f: &str| format!("{prefix}.{f}");
        if self.id.is_empty() || self.id.len() > 128 {
            return Err(Error::invalid(field("id"), "must be 1 to 128 characters"));
        }
        if self.kind != "box" {
            return Err(Error::invalid(
                field("kind"),
                format!("unknown kind {:?}; valid: \"box\"", self.kind),
            ));
        }
        if let Some(i) = self
            .center_m
            .iter()
            .position(|v| !v.is_finite() || v.abs() > MAX_ABS_CENTER_M)
        {
            return Err(Error::invalid(
                format!("{}[{i}]", field("center_m")),
                format!(
                    "must be in [-{MAX_ABS_CENTER_M}, {MAX_ABS_CENTER_M}] m, got {}",
                    self.center_m[i]
                ),
            ));
        }
        if let Some(i) = self
            .half_extents_m
            .iter()
            .position(|v| !v.is_finite() || *v <= 0.0 || *v > MAX_HALF_EXTENT_M)
        {
            return Err(Error::invalid(
                format!("{}[{i}]", field("half_extents_m")),
                format!(
                    "must be in (0, {MAX_HALF_EXTENT_M}] m, got {}",
                    self.half_extents_m[i]
                ),
            ));
        }
        if let Some(i) = self.quat_wxyz.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(
                format!("{}[{i}]", field("quat_wxyz")),
                "must be finite",
            ));
        }
        let norm = self.quat_wxyz.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > QUAT_NORM_TOLERANCE {
            return Err(Error::invalid(
                field("quat_wxyz"),
                format!("must be a unit quaternion, norm is {norm}"),
            ));
        }
        Ok(())
    }
}

impl Scene {
    /// Validate every obstacle (unique ids, finite, positive extents, unit quaternions).
    pub fn to_boxes(&self) -> Result<Vec<BoxShape>> {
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
                o.to_box(i)
            })
            .collect()
    }
}
