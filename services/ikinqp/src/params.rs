//! Corrector parameters, defined once: the `define_params!` list below generates the struct
//! (with its JSON/TOML form through serde), the defaults, the physical ranges
//! ([`FIELDS`]), and the `ikq.v1.CorrectorParams` message (`proto/ikq/v1/params.proto` is
//! written from [`FIELDS`] by `ikq-corrector params --proto`, and a test keeps it current).
//! Defaults are the paper's (Appendix A) where it gives them; a robot model's controller
//! block overrides the controller's facts ([`Params::for_model`]).

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// How a returned point turns into motion. See [`Params::tracking_model`].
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

/// What the loop does when the arm is stuck in front of an obstacle. See [`Params::detour`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DetourMode {
    /// Nothing: the corrector only projects the policy's proposals.
    Off,
    /// Plan a detour to where the policy, imagined in the corrector's model without the
    /// obstacles, would take the arm (the detour planner's).
    #[default]
    Imagined,
}

/// How the executing loop turns a corrected point into the simulator's action. See
/// [`Params::execution`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Execution {
    /// Each point's set-point (`setpoint_rad`), in the controller's units: the arm moves as
    /// the corrector planned it.
    #[default]
    Setpoint,
    /// The paper's Algorithm 1 read literally (line 8): the action is `q_c[i] - q_measured`
    /// in radians, which the joint-position controller scales by `setpoint_limit_rad`, so the
    /// arm lags its plan (issue 38).
    PaperUnscaled,
}

/// Most QP steps one correction may take (t1_s / dt_s).
pub const MAX_STEPS: usize = 200;

/// The allowed range of one number: `min` (exclusive if `min_open`) to `max` (inclusive).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Range {
    pub min: f64,
    pub min_open: bool,
    pub max: f64,
}

const fn closed(min: f64, max: f64) -> Option<Range> {
    Some(Range {
        min,
        min_open: false,
        max,
    })
}

const fn open(min: f64, max: f64) -> Option<Range> {
    Some(Range {
        min,
        min_open: true,
        max,
    })
}

/// One parameter as the schema describes it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Field {
    pub name: &'static str,
    /// Its type in `ikq.v1.CorrectorParams` (`double`, `bool`, `uint32`, `string`,
    /// `repeated double`).
    pub proto: &'static str,
    pub unit: &'static str,
    pub doc: &'static str,
    /// For numbers (each element of a vector): the allowed range.
    pub range: Option<Range>,
}

impl Field {
    fn refuse(&self, what: String, v: f64) -> Error {
        let r = self.range.unwrap_or(Range {
            min: f64::NAN,
            min_open: false,
            max: f64::NAN,
        });
        Error::invalid(what, format!("must be in {}, got {v}", self.range_text(&r)))
    }

    /// `[min, max] unit` or `(min, max] unit`.
    fn range_text(&self, r: &Range) -> String {
        let lo = if r.min_open { "(" } else { "[" };
        let unit = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        format!("{lo}{}, {}]{unit}", r.min, r.max)
    }

    /// `v` inside the range (NaN and infinities never are); the error names the field.
    pub fn check_number(&self, field: String, v: f64) -> Result<()> {
        let Some(r) = self.range else { return Ok(()) };
        let above_min = if r.min_open { v > r.min } else { v >= r.min };
        if above_min && v <= r.max {
            Ok(())
        } else {
            Err(self.refuse(field, v))
        }
    }
}

/// A parameter value that knows how to check itself against its [`Field`].
trait Checked {
    fn check(&self, f: &Field) -> Result<()>;
}

impl Checked for f64 {
    fn check(&self, f: &Field) -> Result<()> {
        f.check_number(format!("params.{}", f.name), *self)
    }
}

impl Checked for u32 {
    fn check(&self, f: &Field) -> Result<()> {
        f.check_number(format!("params.{}", f.name), f64::from(*self))
    }
}

impl Checked for Vec<f64> {
    fn check(&self, f: &Field) -> Result<()> {
        for (i, v) in self.iter().enumerate() {
            f.check_number(format!("params.{}[{i}]", f.name), *v)?;
        }
        Ok(())
    }
}

impl Checked for bool {
    fn check(&self, _: &Field) -> Result<()> {
        Ok(())
    }
}

impl Checked for TrackingModel {
    fn check(&self, _: &Field) -> Result<()> {
        Ok(())
    }
}

impl Checked for DetourMode {
    fn check(&self, _: &Field) -> Result<()> {
        Ok(())
    }
}

impl Checked for Execution {
    fn check(&self, _: &Field) -> Result<()> {
        Ok(())
    }
}

/// The one list of parameters: doc, name, type, default, proto type, unit, range.
macro_rules! define_params {
    ($( #[doc = $doc:literal] $name:ident : $ty:ty = $default:expr, $proto:literal, $unit:literal, $range:expr; )*) => {
        /// Every parameter is overridable per request (JSON `params`, the `[corrector]` table of
        /// an experiment, `ikq.v1.CorrectorParams`); unknown keys are an error.
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields, default)]
        pub struct Params {
            $( #[doc = $doc] pub $name: $ty, )*
        }

        impl Default for Params {
            fn default() -> Self {
                Self { $( $name: $default, )* }
            }
        }

        /// Every parameter, in the order of the list (and of the proto message's field numbers).
        pub const FIELDS: &[Field] = &[
            $( Field { name: stringify!($name), proto: $proto, unit: $unit, doc: $doc.trim_ascii(), range: $range }, )*
        ];

        impl Params {
            fn check_ranges(&self) -> Result<()> {
                let mut fields = FIELDS.iter();
                $(
                    if let Some(f) = fields.next() {
                        Checked::check(&self.$name, f)?;
                    }
                )*
                Ok(())
            }
        }
    };
}

define_params! {
    /// Time given to reach the proposed target q1 (paper: 0.5 s).
    t1_s: f64 = 0.5, "double", "s", open(0.0, 5.0);
    /// Time between trajectory points, one control step (paper: 0.05 s).
    dt_s: f64 = 0.05, "double", "s", closed(0.001, 1.0);
    /// Collision buffer: no returned point is closer than this (paper: 0.015 m).
    buffer_m: f64 = 0.015, "double", "m", closed(0.0, 0.5);
    /// Joint velocity at t1, one value per joint (paper: 0; empty: 0 for every joint).
    qd1_rad_s: Vec<f64> = Vec::new(), "repeated double", "rad/s", closed(-20.0, 20.0);
    /// Follow a cubic Hermite spline from (q0, q̇0) to (q1, q̇1); otherwise aim at q1 directly.
    interpolate: bool = true, "bool", "", None;
    /// The proposed step q1 - q0 is clipped per joint to ±this where the executing loop forms the proposal (paper: ±0.2; read by the loop, not by a correction: the corrector aims at q1 as given).
    action_clip_rad: f64 = 0.2, "double", "rad", open(0.0, std::f64::consts::PI);
    /// Pairs closer than this get a linearised collision constraint.
    influence_m: f64 = 0.10, "double", "m", open(0.0, 1.0);
    /// Extra distance the linearised constraint keeps, absorbing linearisation error.
    linearization_margin_m: f64 = 0.003, "double", "m", closed(0.0, 0.1);
    /// Share of the gap above buffer + margin that one step may close (1 = the plain linearised constraint; smaller = a velocity damper that slows the arm near obstacles).
    collision_gain: f64 = 0.15, "double", "", open(0.0, 1.0);
    /// In failsafe, pairs inside the buffer must move apart by this much per step (more than the arm's per-step tracking error, so executed steps still gain clearance; docs/safety.md).
    failsafe_retreat_m: f64 = 0.002, "double", "m", closed(0.0, 0.05);
    /// Joint position limits are tightened by this margin ε.
    joint_limit_margin_rad: f64 = 0.01, "double", "rad", closed(0.0, 0.5);
    /// Weight of the position tracking term |q_k + uΔt − q_ref|².
    w_position: f64 = 1000.0, "double", "", closed(0.0, 1e6);
    /// Weight of the velocity tracking term |u − q̇_ref|².
    w_velocity: f64 = 0.1, "double", "", closed(0.0, 1e6);
    /// Weight of the smoothness term |u − u_{k−1}|².
    w_smooth: f64 = 0.05, "double", "", closed(0.0, 1e6);
    /// A step whose exact check fails is halved at most this many times before truncating.
    max_shrinks: u32 = 4, "uint32", "halvings", closed(0.0, 10.0);
    /// How a returned point turns into motion: "velocity" (the first-order model q_{k+1} = q_k + u Δt, the point is the set-point) or "pd" (the arm's joint position controller with momentum; each point carries the set-point that makes the arm reach it). A robot model's controller block sets it.
    tracking_model: TrackingModel = TrackingModel::Velocity, "string", "", None;
    /// pd: the controller's stiffness kp (robosuite's kp).
    controller_kp: f64 = 50.0, "double", "1/s^2", closed(0.1, 1e4);
    /// pd: the controller's damping ratio (kd = 2 √kp · ratio).
    controller_damping_ratio: f64 = 0.25, "double", "", closed(0.01, 10.0);
    /// pd: the most a set-point may lead the measured position per step.
    setpoint_limit_rad: f64 = 0.05, "double", "rad", open(0.0, 1.0);
    /// Points keep this much beyond the buffer (unless already closer, then they may not get closer): room for the arm's tracking error between the planned and the executed motion.
    tracking_margin_m: f64 = 0.0, "double", "m", closed(0.0, 0.1);
    /// A moving obstacle (one with a velocity) is planned against as moving at that velocity, off by at most an acceleration of this much nobody modelled: the certificate holds while it accelerates no harder (docs/safety.md, SAFE-14). Fixed obstacles are unaffected.
    obstacle_accel_m_s2: f64 = 5.0, "double", "m/s^2", closed(0.0, 100.0);
    /// How fast any point of a moving obstacle (one with a velocity) can move, in any direction: where it can be t seconds on is within this times t of where it was measured (SaRA's model of a person; the default is the hand speed of ISO 13855). The shield assumes it; the corrector uses it where it bounds a step's obstacle tighter than its prediction does (SAFE-14).
    obstacle_speed_m_s: f64 = 2.0, "double", "m/s", closed(0.0, 10.0);
    /// A policy plan that a moving obstacle cuts to fewer certified steps than this (but not to none) gives way to it: the arm holds where that is certified for longer (status evading, target hold: it waits for the obstacle to pass), else backs away from it where that is certified as long (target retreat). The default, the default plan's 10 steps, gives way wherever a passing obstacle cuts the plan (chosen on tuning seeds of the people scenes: 4, 6, 8, 10). 0: never.
    yield_below_steps: u32 = 10, "uint32", "steps", closed(0.0, 200.0);
    /// Where a moving obstacle leaves no certified step, or has the arm inside the buffer, the arm retreats along the gradient of its distance from it: the retreat's goal is this far from q0 in the joint that moves most, reached over t1_s (docs/safety.md, SAFE-14).
    retreat_step_rad: f64 = 0.4, "double", "rad", open(0.0, std::f64::consts::PI);
    /// The arm yields (yield_below_steps) only to an obstacle measured moving at least this fast, and only where it is that obstacle that cut the plan: one standing still would not pass, so waiting for it would hold the arm for as long as it stands (its plan, cut short, is still certified against where it can get to at obstacle_speed_m_s). 0: to any moving obstacle, standing or not.
    yield_min_speed_m_s: f64 = 0.05, "double", "m/s", closed(0.0, 10.0);
    /// The loop's answer to an arm stuck in front of an obstacle (read by the executing loop, not by a correction): "imagined" (default): when over detour_stall_steps steps, a limit shaping every reply, the tool point covers less than 5 % of what the policy's proposals ask of it, the loop imagines the policy in the corrector's model without the obstacles (the arm moving as tracking_model says); where that way comes within the buffer of what is around, it plans a joint-space detour (RRT-Connect, every vertex detour_clearance_m beyond the buffer) to where the imagined policy takes the arm and proposes its points instead of the policy's until it is done; every executed point is still corrected and certified (docs/corrector.md, detours). "off": the policy's proposals only.
    detour: DetourMode = DetourMode::Imagined, "string", "", None;
    /// How far beyond the buffer every configuration of a planned detour keeps (m): room for the corrector to track it without being stopped by the same obstacle again.
    detour_clearance_m: f64 = 0.02, "double", "m", closed(0.0, 0.2);
    /// The most RRT-Connect iterations one detour may take (each an extension and a connection attempt); beyond it no detour is planned.
    detour_max_iterations: u32 = 400, "uint32", "", closed(1.0, 10000.0);
    /// The stall window: control steps in a row, a limit shaping each reply, over which the tool point covering less than 5 % of what the proposals ask is a stall.
    detour_stall_steps: u32 = 5, "uint32", "steps", closed(1.0, 1000.0);
    /// How the executing loop turns each executed point into the simulator's action (read by the loop, not by a correction): "setpoint" (default): the point's set-point (setpoint_rad) in the controller's units, so the arm moves as the corrector planned; "paper-unscaled": the paper's Algorithm 1 read literally, the action is q_c[i] - q_measured in radians, which the joint-position controller scales by setpoint_limit_rad, so the arm lags its certified plan, and each step is checked before it is commanded instead (its end, predicted with the controller model, keeps buffer_m + tracking_margin_m; fixed scenes only) (issue 38; docs/corrector.md).
    execution: Execution = Execution::Setpoint, "string", "", None;
    /// How many control steps every obstacle must have been measured slower than yield_min_speed_m_s before a detour goes around what blocks the arm (read by the loop): one that moves is yielded to and passes, and one that has just stopped may go on (a person's arm that pauses); an obstacle never seen moving is gone around at once.
    detour_wait_steps: u32 = 20, "uint32", "steps", closed(0.0, 1000.0);
    /// Weight of the end effector's position error in a pose proposal's task term |J_p u Δt − e_p|² (1/m²; the inverse kinematics inside the QP, docs/corrector.md, task-space proposals). 0: the position is not asked for.
    w_pose_position: f64 = 1e4, "double", "1/m^2", closed(0.0, 1e8);
    /// Weight of the end effector's orientation error in a pose proposal's task term |J_r u Δt − e_r|² (1/rad²). 0: the orientation is not asked for.
    w_pose_orientation: f64 = 1e3, "double", "1/rad^2", closed(0.0, 1e8);
    /// A pose proposal counts as reached (the reply's pose_error.reached) when the last point's end effector is within this distance of the target's position.
    pose_tolerance_m: f64 = 0.001, "double", "m", closed(1e-6, 1.0);
    /// A pose proposal counts as reached when, besides pose_tolerance_m, the last point's end effector is turned within this angle of the target's orientation.
    pose_tolerance_rad: f64 = 0.01, "double", "rad", closed(1e-6, std::f64::consts::PI);
}

/// The facts of a robot's joint position controller, as its model ships them: what the
/// corrector plans with unless a request says otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// One control step (s): the time between trajectory points.
    pub control_dt_s: f64,
    pub kp: f64,
    pub damping_ratio: f64,
    /// The most one step's set-point may lead the measured position (rad).
    pub setpoint_limit_rad: f64,
    pub tracking_model: TrackingModel,
    /// Room kept for the arm's tracking error (m).
    pub tracking_margin_m: f64,
}

impl Params {
    /// Number of QP steps in one correction (t1 / Δt).
    pub fn steps(&self) -> usize {
        (self.t1_s / self.dt_s).round() as usize
    }

    /// The defaults for a robot whose controller is `c`: the paper's defaults with the
    /// controller's facts (control step, gains, set-point limit, tracking model and margin).
    pub fn for_controller(c: &ControllerSpec) -> Self {
        Self {
            dt_s: c.control_dt_s,
            controller_kp: c.kp,
            controller_damping_ratio: c.damping_ratio,
            setpoint_limit_rad: c.setpoint_limit_rad,
            tracking_model: c.tracking_model,
            tracking_margin_m: c.tracking_margin_m,
            ..Self::default()
        }
    }

    /// `base` with the keys of `overrides` (a JSON object of parameter names) replaced, then
    /// validated. An unknown key, a wrong type or a value out of range is an error naming it.
    pub fn with_overrides(base: &Params, overrides: &serde_json::Value) -> Result<Self> {
        let serde_json::Value::Object(changes) = overrides else {
            return Err(Error::invalid(
                "params",
                "must be an object of parameter names",
            ));
        };
        let mut merged = match serde_json::to_value(base) {
            Ok(serde_json::Value::Object(m)) => m,
            _ => return Err(Error::invalid("params", "cannot represent the defaults")),
        };
        for (k, v) in changes {
            if !FIELDS.iter().any(|f| f.name == k) {
                let names: Vec<&str> = FIELDS.iter().map(|f| f.name).collect();
                return Err(Error::invalid(
                    format!("params.{k}"),
                    format!("unknown parameter; valid: {}", names.join(", ")),
                ));
            }
            merged.insert(k.clone(), v.clone());
        }
        let p: Params = match serde_json::from_value(serde_json::Value::Object(merged)) {
            Ok(p) => p,
            // A wrong type: find the key that has it, so the error names the field.
            Err(e) => return Err(wrong_type(base, changes, e)),
        };
        p.validate()?;
        Ok(p)
    }

    /// Check ranges and consistency; the error names the field and its allowed range.
    pub fn validate(&self) -> Result<()> {
        self.check_ranges()?;
        if self.w_position + self.w_velocity + self.w_smooth <= 0.0 {
            return Err(Error::invalid(
                "params.w_*",
                "at least one cost weight must be > 0",
            ));
        }
        let steps = self.t1_s / self.dt_s;
        if (steps - steps.round()).abs() > 1e-9
            || !(1.0..=MAX_STEPS as f64).contains(&steps.round())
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

/// The error for overrides that do not deserialize: the first key whose value alone breaks
/// `base`, named.
fn wrong_type(
    base: &Params,
    changes: &serde_json::Map<String, serde_json::Value>,
    all: serde_json::Error,
) -> Error {
    let Ok(serde_json::Value::Object(start)) = serde_json::to_value(base) else {
        return Error::invalid("params", all.to_string());
    };
    for (k, v) in changes {
        let mut one = start.clone();
        one.insert(k.clone(), v.clone());
        if let Err(e) = serde_json::from_value::<Params>(serde_json::Value::Object(one)) {
            return Error::invalid(
                format!("params.{k}"),
                format!("{e}; valid: see `ikq-corrector params`"),
            );
        }
    }
    Error::invalid("params", all.to_string())
}

/// `ikq.v1.CorrectorParams` as proto3 text, generated from [`FIELDS`]: every field optional
/// (absent = the robot's default), field numbers in list order.
pub fn proto_message() -> String {
    let mut out = String::from(
        "// Generated from services/ikinqp/src/params.rs by `ikq-corrector params --proto`; do not edit.\n\
         // Overrides of the corrector's parameters: an absent field keeps the robot's default\n\
         // (`ikq-corrector params` prints the defaults and ranges).\n\
         syntax = \"proto3\";\npackage ikq.v1;\n\nmessage CorrectorParams {\n",
    );
    for (i, f) in FIELDS.iter().enumerate() {
        let mut doc = f.doc.to_owned();
        if let Some(r) = f.range {
            doc.push_str(&format!(" Range {}.", f.range_text(&r)));
        }
        for line in wrap(&doc, 94) {
            out.push_str(&format!("  // {line}\n"));
        }
        let label = if f.proto.starts_with("repeated") {
            ""
        } else {
            "optional "
        };
        let empty = if f.proto.starts_with("repeated") {
            "  // empty = the default"
        } else {
            ""
        };
        out.push_str(&format!(
            "  {label}{} {} = {};{empty}\n",
            f.proto,
            f.name,
            i + 1
        ));
    }
    out.push_str("}\n");
    out
}

fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for word in text.split_whitespace() {
        let last = lines.last_mut().map(|l| l.len()).unwrap_or(0);
        if last > 0 && last + 1 + word.len() > width {
            lines.push(String::new());
        }
        if let Some(l) = lines.last_mut() {
            if !l.is_empty() {
                l.push(' ');
            }
            l.push_str(word);
        }
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SEC-1: every range refuses NaN, infinities and values just outside it, and the
    /// defaults are inside every range.
    #[test]
    fn ranges_refuse_what_is_outside_and_the_defaults_are_inside() {
        for f in FIELDS {
            let Some(r) = f.range else { continue };
            assert!(f.check_number(f.name.into(), r.max).is_ok(), "{f:?}");
            for bad in [
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
                r.max * 1.001 + 1e-9,
            ] {
                let e = f.check_number(f.name.into(), bad).expect_err("refused");
                assert!(e.to_string().contains(f.name), "{e}");
            }
            assert_eq!(
                f.check_number(f.name.into(), r.min).is_ok(),
                !r.min_open,
                "{f:?}"
            );
        }
        Params::default().validate().expect("defaults are valid");
        let p = Params {
            max_shrinks: 11,
            ..Params::default()
        };
        assert!(
            matches!(p.validate(), Err(Error::Invalid { field, .. }) if field == "params.max_shrinks")
        );
        let p = Params {
            qd1_rad_s: vec![0.0, 0.0, 30.0, 0.0, 0.0, 0.0, 0.0],
            ..Params::default()
        };
        assert!(
            matches!(p.validate(), Err(Error::Invalid { field, .. }) if field == "params.qd1_rad_s[2]")
        );
    }

    /// proto/ikq/v1/params.proto is what the list generates (`IKQ_BLESS=1 cargo test -p ikinqp
    /// params_proto` rewrites it after a deliberate change; field numbers follow the list, so
    /// append new parameters at its end).
    #[test]
    fn params_proto_is_generated_from_the_list() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../proto/ikq/v1/params.proto");
        let fresh = proto_message();
        if std::env::var_os("IKQ_BLESS").is_some() {
            std::fs::write(&path, &fresh).expect("write params.proto");
        }
        let committed = std::fs::read_to_string(&path).expect("read params.proto");
        assert_eq!(
            committed, fresh,
            "proto/ikq/v1/params.proto is stale: IKQ_BLESS=1 cargo test -p ikinqp params_proto"
        );
    }

    #[test]
    fn overrides_apply_on_a_base_and_unknown_or_bad_ones_are_refused() {
        let c = ControllerSpec {
            control_dt_s: 0.05,
            kp: 50.0,
            damping_ratio: 0.25,
            setpoint_limit_rad: 0.05,
            tracking_model: TrackingModel::Pd,
            tracking_margin_m: 0.003,
        };
        let base = Params::for_controller(&c);
        assert_eq!(base.tracking_model, TrackingModel::Pd);
        let p = Params::with_overrides(&base, &serde_json::json!({"buffer_m": 0.03})).expect("ok");
        assert_eq!((p.buffer_m, p.tracking_model), (0.03, TrackingModel::Pd));
        let e = Params::with_overrides(&base, &serde_json::json!({"bufer_m": 0.03}))
            .expect_err("unknown");
        assert!(e.to_string().contains("params.bufer_m"), "{e}");
        let e = Params::with_overrides(&base, &serde_json::json!({"controller_kp": 1e80}))
            .expect_err("range");
        assert!(e.to_string().contains("params.controller_kp"), "{e}");
        assert!(Params::with_overrides(&base, &serde_json::json!({"buffer_m": "x"})).is_err());
        // The loop's modes: a known one applies, an unknown one is an error naming its field.
        let p = Params::with_overrides(&base, &serde_json::json!({"execution": "paper-unscaled"}))
            .expect("ok");
        assert_eq!(p.execution, Execution::PaperUnscaled);
        for (key, value) in [("execution", "paper"), ("detour", "sometimes")] {
            let e = Params::with_overrides(&base, &serde_json::json!({ key: value }))
                .expect_err("unknown mode");
            assert!(e.to_string().contains(&format!("params.{key}")), "{e}");
        }
        assert_eq!(FIELDS.len(), 35);
    }
}
