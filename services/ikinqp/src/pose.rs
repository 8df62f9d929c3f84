//! Task-space proposals: a pose of the end effector instead of a joint target.
//!
//! The inverse kinematics is a cost inside each step's QP, as mink's `FrameTask` is: the step's
//! joint velocity u is asked to move the end effector by the pose reference's error over the
//! step, to the Jacobian's first order (|J u Δt − e|², [`crate::qp::objective::pose_tracking`]).
//! The next step measures the error again with the exact forward kinematics, so what the first
//! order missed is taken up there. The limits and the exact check of every point are those of
//! any proposal: the motion is certified the same way. A target out of reach gets the certified
//! motion nearest to it, and the reply's [`PoseResidual`] says how far from it the motion ends.

use nalgebra::{Isometry3, UnitQuaternion, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::JointVector;
use crate::error::{Error, Result};
use crate::model::RobotModel;

/// Largest |coordinate| of a proposed position (m): far beyond any arm's reach, finite.
pub const MAX_POSITION_M: f64 = 10.0;

/// The frame a pose proposal's numbers are given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Frame {
    /// The corrector's world frame (the one obstacles are given in).
    World,
    /// The arm's base frame (robosuite's `OSC_POSE` deltas are in it).
    Base,
    /// The end effector's own frame at the start: a pose in it is relative to where the end
    /// effector is, so it is always a change.
    Eef,
}

impl Frame {
    pub const NAMES: [&'static str; 3] = ["world", "base", "eef"];

    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "" | "world" => Ok(Self::World),
            "base" => Ok(Self::Base),
            "eef" => Ok(Self::Eef),
            other => Err(Error::invalid(
                "eef_target.frame",
                format!("unknown frame {other:?}; valid: {}", Self::NAMES.join(", ")),
            )),
        }
    }
}

/// A pose of the end effector. Orientation as a rotation matrix's quaternion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub position_m: Vector3<f64>,
    pub rotation: UnitQuaternion<f64>,
}

impl Pose {
    pub fn of(frame: &Isometry3<f64>) -> Self {
        Self {
            position_m: frame.translation.vector,
            rotation: frame.rotation,
        }
    }

    /// What moves `at` onto `self` (world frame): the position difference, then the rotation
    /// vector of R_self R_atᵀ, the turn an angular velocity ω held for Δt gives as ω Δt.
    pub fn error_from(&self, at: &Pose) -> Vector6<f64> {
        let turn = (self.rotation * at.rotation.inverse()).scaled_axis();
        let d = self.position_m - at.position_m;
        Vector6::new(d.x, d.y, d.z, turn.x, turn.y, turn.z)
    }
}

/// A proposal as a pose of the end effector: validated, not yet resolved against the start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseProposal {
    frame: Frame,
    delta: bool,
    position_m: Vector3<f64>,
    rotation_rad: Vector3<f64>,
}

impl PoseProposal {
    /// `position_m` (3) and `rotation_rad` (3, an axis-angle vector) in `frame`; with `delta`
    /// they are a change from the start pose (the position added, the rotation turned after
    /// the start's orientation), else the pose itself. Errors name the field.
    pub fn new(
        frame: Frame,
        delta: bool,
        position_m: &[f64],
        rotation_rad: &[f64],
    ) -> Result<Self> {
        let vector = |name: &str, v: &[f64]| -> Result<Vector3<f64>> {
            let field = format!("eef_target.{name}");
            if v.len() != 3 {
                return Err(Error::invalid(
                    field,
                    format!("expected 3 values, got {}", v.len()),
                ));
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::invalid(format!("{field}[{i}]"), "must be finite"));
            }
            Ok(Vector3::new(v[0], v[1], v[2]))
        };
        let position_m = vector("position_m", position_m)?;
        let rotation_rad = vector("rotation_rad", rotation_rad)?;
        if let Some(i) = position_m.iter().position(|x| x.abs() > MAX_POSITION_M) {
            return Err(Error::invalid(
                format!("eef_target.position_m[{i}]"),
                format!("must be in [-{MAX_POSITION_M}, {MAX_POSITION_M}] m"),
            ));
        }
        if rotation_rad.norm() > std::f64::consts::PI + 1e-9 {
            return Err(Error::invalid(
                "eef_target.rotation_rad",
                "an axis-angle vector of at most pi rad (every orientation has one)",
            ));
        }
        Ok(Self {
            frame,
            delta,
            position_m,
            rotation_rad,
        })
    }

    /// The target pose in the world frame, from the start's frames (`forward` at q0).
    pub fn resolve<const N: usize>(&self, model: &RobotModel<N>, start: &[Isometry3<f64>]) -> Pose {
        let here = Pose::of(&start[model.eef_link()]);
        let turn = UnitQuaternion::from_scaled_axis(self.rotation_rad);
        let base = model.world_from_base.rotation;
        match (self.frame, self.delta) {
            (Frame::World, false) => Pose {
                position_m: self.position_m,
                rotation: turn,
            },
            (Frame::World, true) => Pose {
                position_m: here.position_m + self.position_m,
                rotation: turn * here.rotation,
            },
            (Frame::Base, false) => Pose::of(
                &(model.world_from_base * Isometry3::from_parts(self.position_m.into(), turn)),
            ),
            (Frame::Base, true) => Pose {
                position_m: here.position_m + base * self.position_m,
                rotation: base * turn * base.inverse() * here.rotation,
            },
            (Frame::Eef, _) => Pose {
                position_m: here.position_m + here.rotation * self.position_m,
                rotation: here.rotation * turn,
            },
        }
    }
}

/// A request's proposal: a joint target or a pose of the end effector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Proposal<const N: usize = 7> {
    /// A joint target, aimed at as given (the loop that forms it clips the step to
    /// ±`action_clip_rad`).
    Joints(JointVector<N>),
    /// A pose of the end effector, reached by the inverse kinematics inside each step's QP.
    Pose(PoseProposal),
}

/// A pose proposal as a request carries it (JSON `eef_target`, proto `PoseProposal`).
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct EefTarget {
    /// "world" (default), "base" or "eef" ([`Frame`]).
    #[serde(default)]
    pub frame: String,
    /// A change from the start pose, not the pose itself.
    #[serde(default)]
    pub delta: bool,
    pub position_m: Vec<f64>,
    /// Axis-angle (rad): the orientation, or the turn.
    pub rotation_rad: Vec<f64>,
}

impl EefTarget {
    pub fn proposal(&self) -> Result<PoseProposal> {
        PoseProposal::new(
            Frame::parse(&self.frame)?,
            self.delta,
            &self.position_m,
            &self.rotation_rad,
        )
    }
}

/// The proposal of a request that carries `q1_rad` (empty: none) and `eef_target`: exactly one
/// of them (the numbers of q1 are checked with the request's other joint vectors).
pub fn proposal_of<const N: usize>(
    q1_rad: &[f64],
    eef_target: Option<&EefTarget>,
) -> Result<Proposal<N>> {
    match (q1_rad.is_empty(), eef_target) {
        (false, None) if q1_rad.len() != N => Err(Error::invalid(
            "q1_rad",
            format!("expected {N} values, got {}", q1_rad.len()),
        )),
        (false, None) => Ok(Proposal::Joints(JointVector::<N>::from_column_slice(
            q1_rad,
        ))),
        (true, Some(t)) => t.proposal().map(Proposal::Pose),
        (empty, _) => Err(Error::invalid(
            "q1_rad",
            format!(
                "a proposal is q1_rad (a joint target) or eef_target (a pose of the end effector); this request has {}",
                if empty { "neither" } else { "both" }
            ),
        )),
    }
}

/// The pose the rollout tracks at time t: from the start pose to the target along a smooth
/// step (3s² − 2s³ of t / t1: position on the line, orientation on the great circle), or the
/// target itself when interpolation is off (`interpolate`).
#[derive(Debug, Clone, Copy)]
pub struct PoseReference {
    pub start: Pose,
    pub goal: Pose,
    pub t1_s: f64,
    pub interpolate: bool,
}

impl PoseReference {
    pub fn at(&self, t_s: f64) -> Pose {
        if !self.interpolate {
            return self.goal;
        }
        let s = (t_s / self.t1_s).clamp(0.0, 1.0);
        let s = s * s * (3.0 - 2.0 * s);
        let rotation = self
            .start
            .rotation
            .try_slerp(&self.goal.rotation, s, 1e-12)
            .unwrap_or(self.goal.rotation);
        Pose {
            position_m: self.start.position_m.lerp(&self.goal.position_m, s),
            rotation,
        }
    }
}

/// How far the end of a correction lies from a pose target: the reply's answer to whether the
/// target was reached.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseResidual {
    /// Distance from the last point's end effector to the target's position (m).
    pub position_m: f64,
    /// Angle of the turn left from the last point's orientation to the target's (rad).
    pub orientation_rad: f64,
    /// Both within the request's `pose_tolerance_m` and `pose_tolerance_rad`.
    pub reached: bool,
}

impl PoseResidual {
    pub fn of(goal: &Pose, at: &Pose, tolerance_m: f64, tolerance_rad: f64) -> Self {
        let e = goal.error_from(at);
        let position_m = e.fixed_rows::<3>(0).norm();
        let orientation_rad = e.fixed_rows::<3>(3).norm();
        Self {
            position_m,
            orientation_rad,
            reached: position_m <= tolerance_m && orientation_rad <= tolerance_rad,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn pose(p: [f64; 3], r: [f64; 3]) -> Pose {
        Pose {
            position_m: Vector3::from(p),
            rotation: UnitQuaternion::from_scaled_axis(Vector3::from(r)),
        }
    }

    #[test]
    fn the_error_is_what_moves_one_pose_onto_the_other() {
        let (a, b) = (
            pose([0.1, 0.2, 0.3], [0.2, -0.1, 0.4]),
            pose([0.0, 0.25, 0.2], [0.0, 0.3, 0.1]),
        );
        let e = a.error_from(&b);
        let turned =
            UnitQuaternion::from_scaled_axis(e.fixed_rows::<3>(3).into_owned()) * b.rotation;
        assert_relative_eq!(turned, a.rotation, epsilon = 1e-12);
        assert_relative_eq!(
            b.position_m + e.fixed_rows::<3>(0),
            a.position_m,
            epsilon = 1e-12
        );
        assert_relative_eq!(a.error_from(&a), Vector6::zeros(), epsilon = 1e-12);
    }

    #[test]
    fn the_reference_runs_from_the_start_to_the_goal() {
        let r = PoseReference {
            start: pose([0.0; 3], [0.0; 3]),
            goal: pose([0.2, 0.0, 0.0], [0.0, 0.0, 1.0]),
            t1_s: 0.5,
            interpolate: true,
        };
        assert_relative_eq!(r.at(0.0).position_m, r.start.position_m);
        assert_relative_eq!(r.at(0.5).position_m, r.goal.position_m, epsilon = 1e-12);
        assert_relative_eq!(r.at(0.25).position_m.x, 0.1, epsilon = 1e-12);
        assert_relative_eq!(r.at(0.25).rotation.angle(), 0.5, epsilon = 1e-12);
        let direct = PoseReference {
            interpolate: false,
            ..r
        };
        assert_eq!(direct.at(0.05), r.goal);
    }

    #[test]
    fn bad_proposals_are_refused_naming_the_field() {
        let err = |r: Result<PoseProposal>| match r {
            Err(Error::Invalid { field, .. }) => field,
            other => panic!("expected a refusal, got {other:?}"),
        };
        let ok = [0.0; 3];
        assert_eq!(
            err(PoseProposal::new(Frame::World, false, &[0.0; 2], &ok)),
            "eef_target.position_m"
        );
        assert_eq!(
            err(PoseProposal::new(
                Frame::World,
                false,
                &[0.0, f64::NAN, 0.0],
                &ok
            )),
            "eef_target.position_m[1]"
        );
        assert_eq!(
            err(PoseProposal::new(
                Frame::World,
                false,
                &[0.0, 0.0, 11.0],
                &ok
            )),
            "eef_target.position_m[2]"
        );
        assert_eq!(
            err(PoseProposal::new(Frame::World, true, &ok, &[4.0, 0.0, 0.0])),
            "eef_target.rotation_rad"
        );
        assert!(
            matches!(Frame::parse("tool"), Err(Error::Invalid { field, .. }) if field == "eef_target.frame")
        );
    }
}
