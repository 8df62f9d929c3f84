//! Obstacles that move (SAFE-14): what the corrector assumes a moving obstacle does, where
//! that is stated, and the shapes that hold it during a step under that assumption.
//!
//! A moving obstacle (one that carries a velocity) is measured at the request's t = 0: its
//! pose, and the velocity of its points (a box: its centre's, every point's, the box not
//! turning; a capsule: each end's, its points' in between). Its **assumption** is two bounds,
//! which it declares itself (`max_speed_m_s`, `max_accel_m_s2`) or takes from the request's
//! parameters (`obstacle_speed_m_s`, `obstacle_accel_m_s2`):
//!
//! - A1, speed: no point of it moves faster than `max_speed_m_s`, so at time t each point is
//!   within max_speed·t of where it was measured;
//! - A2, acceleration: no point of it accelerates harder than `max_accel_m_s2`, so at time t
//!   each point is within ½·max_accel·t² of where its measured velocity takes it.
//!
//! A request whose measurement contradicts A1 (a measured speed above the bound) is refused
//! ([`check_measured_speed`]): an assumption the request itself shows broken certifies nothing.
//! Each step is planned and checked against one shape that holds every pose the obstacle can
//! take during the step **under A1 and A2 together**: the smaller of the two enclosures
//! ([`WorldShape::enclosure`]). Each holds the obstacle where its own assumption holds; where
//! both hold, both hold it, so the smaller one does. A certificate is therefore exactly as
//! good as both bounds: an obstacle that may accelerate harder must declare so.

use crate::error::{Error, Result};
use crate::geometry::{BoxShape, Capsule, WorldShape};
use crate::params::Params;

/// The most acceleration an obstacle may declare (m/s²): the range of `obstacle_accel_m_s2`.
pub const MAX_ACCEL_M_S2: f64 = 100.0;
/// How far a measured speed may lie above its bound (m/s): rounding in a velocity measured as
/// a difference of poses. The enclosures use the larger of the two, so this costs nothing in
/// soundness.
pub const SPEED_TOLERANCE_M_S: f64 = 1e-9;

pub use crate::geometry::MotionBounds;

/// The assumption one moving obstacle's certificate holds under (A1 and A2 above).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Assumption {
    pub max_speed_m_s: f64,
    pub max_accel_m_s2: f64,
}

impl MotionBounds {
    /// The bounds, where the obstacle leaves one out the parameters' default.
    pub fn resolve(&self, p: &Params) -> Assumption {
        Assumption {
            max_speed_m_s: self.max_speed_m_s.unwrap_or(p.obstacle_speed_m_s),
            max_accel_m_s2: self.max_accel_m_s2.unwrap_or(p.obstacle_accel_m_s2),
        }
    }
}

impl WorldShape {
    /// What the shape declares of how it can move (empty for a fixed one).
    pub fn bounds(&self) -> MotionBounds {
        match self {
            Self::Box(b) => b.bounds,
            Self::Capsule { bounds, .. } => *bounds,
        }
    }

    /// The same shape, declaring `bounds` of how it can move.
    pub fn bounded(mut self, declared: MotionBounds) -> Self {
        match &mut self {
            Self::Box(b) => b.bounds = declared,
            Self::Capsule { bounds, .. } => *bounds = declared,
        }
        self
    }

    /// The assumption this moving shape is planned under with parameters `p`.
    pub fn assumption(&self, p: &Params) -> Assumption {
        self.bounds().resolve(p)
    }

    /// A shape that holds every pose this one can take between `t0_s` and `t1_s` after it was
    /// measured (t = 0) under A2 alone: every point moves at its measured velocity except for
    /// an acceleration of at most `accel_m_s2`, so at time t it is off the prediction
    /// p0 + v·t by at most ½·accel·t². The answer is the shape predicted for the interval's
    /// middle, grown by the distance its prediction covers in half the interval plus that error
    /// at `t1_s`: speed·(t1 − t0)/2 + ½·accel·t1². (A capsule's points are convex combinations
    /// of its ends, so they are off by no more than the ends are.) A box translates at its
    /// centre's velocity: its orientation is taken as measured, and a turn shows up as its
    /// corners' acceleration. A fixed shape is itself.
    pub fn swept(&self, t0_s: f64, t1_s: f64, accel_m_s2: f64) -> WorldShape {
        let mid_s = 0.5 * (t0_s + t1_s);
        let grow =
            |speed_m_s: f64| 0.5 * speed_m_s * (t1_s - t0_s) + 0.5 * accel_m_s2 * t1_s * t1_s;
        match self {
            Self::Box(b) => match b.velocity_m_s {
                None => self.clone(),
                Some(v) => {
                    let mut pose = b.world_from_box;
                    pose.translation.vector += v * mid_s;
                    let mut out = BoxShape::new(b.id.clone(), pose, b.half_extents_m)
                        .moving(v)
                        .bounded(b.bounds);
                    out.margin_m = b.margin_m + grow(v.norm());
                    Self::Box(out)
                }
            },
            Self::Capsule {
                id,
                capsule,
                velocity_m_s,
                bounds,
            } => match velocity_m_s {
                None => self.clone(),
                Some([va, vb]) => Self::Capsule {
                    id: id.clone(),
                    capsule: Capsule {
                        a: capsule.a + va * mid_s,
                        b: capsule.b + vb * mid_s,
                        radius: capsule.radius + grow(va.norm().max(vb.norm())),
                    },
                    velocity_m_s: *velocity_m_s,
                    bounds: *bounds,
                },
            },
        }
    }

    /// Where a moving shape can be between `t0_s` and `t1_s` after it was measured under its
    /// assumption `a` (A1 and A2 together): the smaller of the two enclosures,
    /// [`WorldShape::swept`] (A2: the prediction, grown by speed·(t1 − t0)/2 + ½·a·t1²) and
    /// [`WorldShape::reachable`] (A1: where it was measured, grown by max_speed·t1). Each
    /// holds every pose its own assumption allows; both hold, so the smaller one does. The
    /// speed bound used is never below the measured speed ([`SPEED_TOLERANCE_M_S`]). A fixed
    /// shape is itself.
    pub fn enclosure(&self, t0_s: f64, t1_s: f64, a: Assumption) -> WorldShape {
        let Some(speed) = self.speed_m_s() else {
            return self.clone();
        };
        let predicted = 0.5 * speed * (t1_s - t0_s) + 0.5 * a.max_accel_m_s2 * t1_s * t1_s;
        let reach = a.max_speed_m_s.max(speed) * t1_s;
        if reach < predicted {
            self.reachable(reach)
        } else {
            self.swept(t0_s, t1_s, a.max_accel_m_s2)
        }
    }

    /// Where a moving shape can be once it has moved up to `by_m` from where it was measured
    /// (any direction; a box keeps its orientation): the shape grown by `by_m` (a capsule's
    /// radius, a box's margin). A fixed shape stays where it is. A1's enclosure: after t
    /// seconds at up to v m/s, `by_m` = v·t.
    pub fn reachable(&self, by_m: f64) -> WorldShape {
        let mut out = self.clone();
        if self.is_moving() {
            match &mut out {
                Self::Box(b) => b.margin_m += by_m,
                Self::Capsule { capsule, .. } => capsule.radius += by_m,
            }
        }
        out
    }

    /// Where a moving shape can be `t_s` after it was measured under A1 alone, with its own
    /// speed bound (the shield's model); a fixed shape is itself.
    pub fn reachable_after(&self, t_s: f64, p: &Params) -> WorldShape {
        match self.speed_m_s() {
            None => self.clone(),
            Some(speed) => self.reachable(self.assumption(p).max_speed_m_s.max(speed) * t_s),
        }
    }
}

/// Every obstacle during step k, from k·Δt to (k+1)·Δt, as the corrector plans and checks that
/// step: a moving one by its enclosure over the interval under its assumption
/// ([`WorldShape::enclosure`]), a fixed one as it is.
pub fn step_enclosures(obstacles: &[WorldShape], p: &Params, k: usize) -> Vec<WorldShape> {
    let (t0, t1) = (k as f64 * p.dt_s, (k + 1) as f64 * p.dt_s);
    obstacles
        .iter()
        .map(|o| o.enclosure(t0, t1, o.assumption(p)))
        .collect()
}

/// Refuse a moving shape measured faster than `max_speed_m_s` (its assumption A1 broken by its
/// own measurement), naming `<prefix>.velocity_m_s` (a box) or the faster end's
/// `a_velocity_m_s` / `b_velocity_m_s` (a capsule) and where the bound came from (`source`).
pub fn check_measured_speed(
    shape: &WorldShape,
    max_speed_m_s: f64,
    prefix: &str,
    source: &str,
) -> Result<()> {
    let (field, speed) = match shape {
        WorldShape::Box(b) => match b.velocity_m_s {
            None => return Ok(()),
            Some(v) => ("velocity_m_s", v.norm()),
        },
        WorldShape::Capsule { velocity_m_s, .. } => match velocity_m_s {
            None => return Ok(()),
            Some([va, vb]) if va.norm() >= vb.norm() => ("a_velocity_m_s", va.norm()),
            Some([_, vb]) => ("b_velocity_m_s", vb.norm()),
        },
    };
    if speed <= max_speed_m_s + SPEED_TOLERANCE_M_S {
        return Ok(());
    }
    Err(Error::invalid(
        format!("{prefix}.{field}"),
        format!(
            "a measured speed of {speed} m/s is above the obstacle's speed bound {max_speed_m_s} m/s ({source}): the assumption the plan would hold under is broken; declare the obstacle's max_speed_m_s"
        ),
    ))
}

/// Refuse a request whose moving obstacles are measured faster than their speed bounds (their
/// own, or else `params.obstacle_speed_m_s`); errors name `scene.obstacles[i]`'s velocity.
pub fn check_measured_speeds(obstacles: &[WorldShape], p: &Params) -> Result<()> {
    for (i, o) in obstacles.iter().enumerate() {
        let source = if o.bounds().max_speed_m_s.is_some() {
            "its max_speed_m_s"
        } else {
            "params.obstacle_speed_m_s"
        };
        check_measured_speed(
            o,
            o.assumption(p).max_speed_m_s,
            &format!("scene.obstacles[{i}]"),
            source,
        )?;
    }
    Ok(())
}
