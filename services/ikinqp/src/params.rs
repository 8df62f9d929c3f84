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

    /// Check ranges and consistency; the error names the field.
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("params.t1_s", self.t1_s),
            ("params.dt_s", self.dt_s),
            ("params.influence_m", self.influence_m),
            ("params.action_clip_rad", self.action_clip_rad),
            ("params.controller_kp", self.controller_kp),
            (
                "params.controller_damping_ratio",
                self.controller_damping_ratio,
            ),
            ("params.setpoint_limit_rad", self.setpoint_limit_rad),
        ];
        for (name, v) in positive {
            if !v.is_finite() || v <= 0.0 {
                return Err(Error::invalid(
                    name,
                    format!("must be finite and > 0, got {v}"),
                ));
            }
        }
        let non_negative = [
            ("params.buffer_m", self.buffer_m),
            ("params.linearization_margin_m", self.linearization_margin_m),
            ("params.tracking_margin_m", self.tracking_margin_m),
            ("params.failsafe_retreat_m", self.failsafe_retreat_m),
            ("params.joint_limit_margin_rad", self.joint_limit_margin_rad),
            ("params.w_position", self.w_position),
            ("params.w_velocity", self.w_velocity),
            ("params.w_smooth", self.w_smooth),
        ];
        for (name, v) in non_negative {
            if !v.is_finite() || v < 0.0 {
                return Err(Error::invalid(
                    name,
                    format!("must be finite and >= 0, got {v}"),
                ));
            }
        }
        if !(self.collision_gain > 0.0 && self.collision_gain <= 1.0) {
            return Err(Error::invalid(
                "params.collision_gain",
                format!("must be in (0, 1], got {}", self.collision_gain),
            ));
        }
        if self.w_position + self.w_velocity + self.w_smooth <= 0.0 {
            return Err(Error::invalid(
                "params.w_*",
                "at least one cost weight must be > 0",
            ));
        }
        let steps = self.t1_s / self.dt_s;
        if (steps - steps.round()).abs() > 1e-9 || !(1.0..=200.0).contains(&steps.round()) {
            return Err(Error::invalid(
                "params.t1_s",
                format!("t1_s / dt_s must be a whole number of steps in 1..=200, got {steps}"),
            ));
        }
        if self.influence_m <= self.buffer_m + self.linearization_margin_m + self.tracking_margin_m
        {
            return Err(Error::invalid(
                "params.influence_m",
                "must exceed buffer_m + linearization_margin_m + tracking_margin_m",
            ));
        }
        if let Some(i) = self.qd1_rad_s.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(
                format!("params.qd1_rad_s[{i}]"),
                "must be finite",
            ));
        }
        if self.max_shrinks > 30 {
            return Err(Error::invalid("params.max_shrinks", "must be <= 30"));
        }
        Ok(())
    }
}
