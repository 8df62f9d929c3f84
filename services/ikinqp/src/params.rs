//! Corrector parameters. Defaults are the paper's (Appendix A) where it gives them.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Every parameter is overridable per request (JSON `params`); unknown keys are an error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Time given to reach the proposed target q1 (paper: 0.5 s).
    pub t1_s: f64,
    /// Time between trajectory points, one control step (paper: 0.05 s).
    pub dt_s: f64,
    /// Collision buffer: no returned point is closer than this (paper: 0.015 m).
    pub buffer_m: f64,
    /// Joint velocity at t1 (paper: 0).
    pub qd1_rad_s: [f64; 7],
    /// Follow a cubic Hermite spline from (q0, q̇0) to (q1, q̇1); otherwise aim at q1 directly.
    pub interpolate: bool,
    /// The proposed step q1 - q0 is clipped per joint to ±this (paper: ±0.2).
    pub action_clip_rad: f64,
    /// Pairs closer than this get a linearised collision constraint.
    pub influence_m: f64,
    /// Extra distance the linearised constraint keeps, absorbing linearisation error.
    pub linearization_margin_m: f64,
    /// Share of the gap above buffer + margin that one step may close (1 = the plain
    /// linearised constraint; smaller = a velocity damper that slows the arm near obstacles).
    pub collision_gain: f64,
    /// In failsafe, pairs inside the buffer must move apart by this much per step.
    pub failsafe_retreat_m: f64,
    /// Joint position limits are tightened by this margin ε.
    pub joint_limit_margin_rad: f64,
    /// Weight of the position tracking term |q_k + uΔt − q_ref|².
    pub w_position: f64,
    /// Weight of the velocity tracking term |u − q̇_ref|².
    pub w_velocity: f64,
    /// Weight of the smoothness term |u − u_{k−1}|².
    pub w_smooth: f64,
    /// A step whose exact check fails is halved at most this many times before truncating.
    pub max_shrinks: u32,
    /// How a returned point turns into motion: `velocity` (DESIGN's first-order model,
    /// q_{k+1} = q_k + u Δt, the point is the set-point) or `pd` (the arm's joint position
    /// controller with momentum; each point carries the set-point that makes the arm reach it).
    pub tracking_model: TrackingModel,
    /// `pd`: the controller's stiffness kp (robosuite's `kp`; the task uses 50).
    pub controller_kp: f64,
    /// `pd`: the controller's damping ratio (kd = 2 √kp · ratio; the task uses 0.25).
    pub controller_damping_ratio: f64,
    /// `pd`: the most a set-point may lead the measured position per step (the task's 0.05).
    pub setpoint_limit_rad: f64,
    /// Points keep this much beyond the buffer (unless already closer, then they may not get
    /// closer): room for the arm's tracking error between the planned and the executed motion.
    pub tracking_margin_m: f64,
}

/// See [`Params::tracking_model`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrackingModel {
    #[default]
    Velocity,
    Pd,
}

impl std::str::FromStr for TrackingModel {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "velocity" => Ok(Self::Velocity),
            "pd" => Ok(Self::Pd),
            other => Err(Error::invalid(
                "params.tracking_model",
                format!("unknown model {other:?}; valid: \"velocity\", \"pd\""),
            )),
        }
    }
}

impl Default for Params {
    fn default() -> Self {
        Self {
            t1_s: 0.5,
            dt_s: 0.05,
            buffer_m: 0.015,
            qd1_rad_s: [0.0; 7],
            interpolate: true,
            action_clip_rad: 0.2,
            influence_m: 0.10,
            linearization_margin_m: 0.003,
            collision_gain: 0.15,
            failsafe_retreat_m: 0.0005,
            joint_limit_margin_rad: 0.01,
            w_position: 1000.0,
            w_velocity: 0.1,
            w_smooth: 0.05,
            max_shrinks: 4,
            tracking_model: TrackingModel::Velocity,
            controller_kp: 50.0,
            controller_damping_ratio: 0.25,
            setpoint_limit_rad: 0.05,
            tracking_margin_m: 0.0,
        }
    }
}

impl Params {
    /// Number of QP steps in one correction (t1 / Δt).
    pub fn steps(&self) -> usize {
        (self.t1_s / self.dt_s).round() as usize
    }

    /// Every real-valued parameter with its value, in the order of [`RANGES`].
    fn values(&self) -> [f64; 17] {
        [
            self.t1_s,
            self.dt_s,
            self.buffer_m,
            self.action_clip_rad,
            self.influence_m,
            self.linearization_margin_m,
            self.collision_gain,
            self.failsafe_retreat_m,
            self.joint_limit_margin_rad,
            self.w_position,
            self.w_velocity,
            self.w_smooth,
            self.controller_kp,
            self.controller_damping_ratio,
            self.setpoint_limit_rad,
            self.tracking_margin_m,
            f64::from(self.max_shrinks),
        ]
    }

    /// Check ranges and consistency; the error names the field and its allowed range.
    pub fn validate(&self) -> Result<()> {
        for (range, v) in RANGES.iter().zip(self.values()) {
            range.check(v)?;
        }
        for (i, v) in self.qd1_rad_s.iter().enumerate() {
            QD1_RANGE.check(*v).map_err(|e| match e {
                Error::Invalid { reason, .. } => {
                    Error::invalid(format!("params.qd1_rad_s[{i}]"), reason)
                }
                other => other,
            })?;
        }
        if self.w_position + self.w_velocity + self.w_smooth <= 0.0 {
            return Err(Error::invalid(
                "params.w_*",
                "at least one cost weight must be > 0",
            ));
        }
        let steps = self.t1_s / self.dt_s;
        if (steps - steps.round()).abs() > 1e-9 || !(1.0..=MAX_STEPS as f64).contains(&steps.round())
        {
            return Err(Error::invalid(
                "params.t1_s",
                format!(
                    "t1_s / dt_s must be a whole number of steps in 1..={MAX_STEPS}, got {steps}"
                ),
            ));
        }
        if self.influence_m <= self.buffer_m + self.linearization_margin_m + self.tracking_margin_m
        {
            return Err(Error::invalid(
                "params.influence_m",
                "must exceed buffer_m + linearization_margin_m + tracking_margin_m",
            ));
        }
        Ok(())
    }
}

/// Most QP steps one correction may take (t1_s / dt_s).
pub const MAX_STEPS: usize = 200;

/// The allowed range of one parameter: `min` (exclusive if `min_open`) to `max` (inclusive).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Range {
    pub field: &'static str,
    pub min: f64,
    pub min_open: bool,
    pub max: f64,
    pub unit: &'static str,
}

impl Range {
    const fn new(field: &'static str, min: f64, min_open: bool, max: f64, unit: &'static str) -> Self {
        Self {
            field,
            min,
            min_open,
            max,
            unit,
        }
    }

    /// `v` inside the range (NaN and infinities never are); the error names the field.
    pub fn check(&self, v: f64) -> Result<()> {
        let above_min = if self.min_open { v > self.min } else { v >= self.min };
        if above_min && v <= self.max {
            return Ok(());
        }
        let open = if self.min_open { "(" } else { "[" };
        Err(Error::invalid(
            format!("params.{}", self.field),
            format!(
                "must be in {open}{}, {}] {}, got {v}",
                self.min, self.max, self.unit
            ),
        ))
    }
}

/// The physical range of every parameter (in the order of `Params::values`). Chosen so that
/// every numeric step of a correction stays finite and one request's work stays bounded; wide
/// enough for any arm this corrector is meant for.
pub const RANGES: [Range; 17] = [
    Range::new("t1_s", 0.0, true, 5.0, "s"),
    Range::new("dt_s", 0.001, false, 1.0, "s"),
    Range::new("buffer_m", 0.0, false, 0.5, "m"),
    Range::new("action_clip_rad", 0.0, true, std::f64::consts::PI, "rad"),
    Range::new("influence_m", 0.0, true, 1.0, "m"),
    Range::new("linearization_margin_m", 0.0, false, 0.1, "m"),
    Range::new("collision_gain", 0.0, true, 1.0, ""),
    Range::new("failsafe_retreat_m", 0.0, false, 0.05, "m"),
    Range::new("joint_limit_margin_rad", 0.0, false, 0.5, "rad"),
    Range::new("w_position", 0.0, false, 1e6, ""),
    Range::new("w_velocity", 0.0, false, 1e6, ""),
    Range::new("w_smooth", 0.0, false, 1e6, ""),
    Range::new("controller_kp", 0.1, false, 1e4, "1/s^2"),
    Range::new("controller_damping_ratio", 0.01, false, 10.0, ""),
    Range::new("setpoint_limit_rad", 0.0, true, 1.0, "rad"),
    Range::new("tracking_margin_m", 0.0, false, 0.1, "m"),
    Range::new("max_shrinks", 0.0, false, 10.0, "halvings"),
];

/// The range of each `qd1_rad_s` entry.
pub const QD1_RANGE: Range = Range::new("qd1_rad_s", -20.0, false, 20.0, "rad/s");

#[cfg(test)]
mod tests {
    use super::*;

    /// SEC-1: every range refuses NaN, infinities and values just outside it, and the
    /// defaults are inside every range.
    #[test]
    fn ranges_refuse_what_is_outside_and_the_defaults_are_inside() {
        for r in RANGES.iter().chain([&QD1_RANGE]) {
            assert!(r.check(r.max).is_ok(), "{r:?}");
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, r.max * 1.001 + 1e-9] {
                let e = r.check(bad).expect_err("refused");
                assert!(e.to_string().contains(r.field), "{e}");
            }
            assert_eq!(r.check(r.min).is_ok(), !r.min_open, "{r:?}");
        }
        Params::default().validate().expect("defaults are valid");
        for (r, v) in RANGES.iter().zip(Params::default().values()) {
            assert!(r.check(v).is_ok(), "default {v} of {}", r.field);
        }
        let p = Params {
            max_shrinks: 11,
            ..Params::default()
        };
        assert!(matches!(p.validate(), Err(Error::Invalid { field, .. }) if field == "params.max_shrinks"));
    }
}
