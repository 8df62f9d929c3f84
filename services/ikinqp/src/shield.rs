//! A safety shield to compare the corrector with (the SaRA idea, issue 18): the policy's own
//! set-point runs unchanged when the arm, executing it for one step and then braking to a
//! stop, provably keeps `buffer_m + tracking_margin_m` from everything it can meet while it
//! moves; otherwise the arm brakes.
//!
//! What it can meet: the fixed world (the model's environment and the obstacles without a
//! velocity) and the arm itself where they are, and each moving obstacle (one with a velocity)
//! anywhere it can have got to by then at up to its speed bound (its own `max_speed_m_s`, else
//! `obstacle_speed_m_s`), in any direction: its shape grown by that speed times the time since
//! it was measured ([`WorldShape::reachable_after`]; its measured velocity is not used, and one
//! measured faster than its bound is refused). Once the plan has the arm stopped, only the fixed world
//! and the arm itself are checked: an obstacle that walks into an arm at rest is outside what
//! a shield can prevent, and SaRA's guarantee is exactly that any contact happens with the
//! robot at rest.
//!
//! The arm's motion is the position controller's model ([`ControllerReach`], `tracking_model =
//! "pd"`): per joint q̈ = kp (s − q) − kd q̇ with the set-point s held for a step. Its reachable
//! set has no gaps between samples: per joint E = kp (q − s)² + q̇² never grows
//! (dE/dt = −2 kd q̇²), so |q − s| ≤ √(E/kp) and |q̇| ≤ √E, hence |q̈| ≤ A = √E (√kp + kd)
//! for good; over a piece of h seconds from q_a to q_b the joint is then within A·h²/8 of the
//! chord between them, i.e. within (q_a + q_b)/2 ± (|q_b − q_a|/2 + A·h²/8). Every
//! configuration in that box has every shape within Σ_j drift_j · halfwidth_j of its place at
//! the box's centre ([`crate::kinematics::drift_bound_m_per_rad`]), and within a self pair one
//! shape moves relative to the other only by the joints between their links; so each pair's
//! exact distance at the centre less its spread bounds that pair over the piece from below.
//! After the last braking step the set-point stays where the arm is, and the joint stays
//! within |q̇|/√kp of it for good.
//!
//! The braking law sets each joint's set-point offset to stop it within one step, as far as
//! `setpoint_limit_rad` allows: δ = clamp(−e q̇ / f). The real controller differs from this
//! model by the tracking error `tracking_margin_m` is there for.

use crate::correct::Corrector;
use crate::error::{Error, Result};
use crate::geometry::{self, WorldShape};
use crate::kinematics::forward;
use crate::params::{Params, TrackingModel};
use crate::qp::limits::controller_reach::ControllerReach;
use crate::{JointVector, Joints};

/// Pieces each control step is cut into for the reachable set (more: tighter, slower).
pub const PIECES_PER_STEP: usize = 8;
/// The most braking steps a plan may take to stop; one that needs more is not verified.
pub const MAX_BRAKE_STEPS: usize = 40;
/// A joint slower than this (rad/s) counts as stopped.
pub const STOPPED_RAD_S: f64 = 1e-3;

/// One shield decision's input: the measured state, the set-point the policy asks for next
/// step, and the obstacles (a moving one carries a velocity).
#[derive(Debug, Clone)]
pub struct ShieldRequest<const N: usize = 7> {
    pub q0: JointVector<N>,
    pub qd0: JointVector<N>,
    /// The policy's set-point for the next step (within `setpoint_limit_rad` of q0).
    pub setpoint: JointVector<N>,
    pub obstacles: std::sync::Arc<[WorldShape]>,
    pub params: Params,
}

/// What the shield lets run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ShieldAction {
    /// The policy's set-point: this step and braking after it keep clear.
    Intended,
    /// The braking law's set-point.
    Brake,
}

impl ShieldAction {
    /// The name the Python module gives it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Intended => "intended",
            Self::Brake => "brake",
        }
    }
}

/// A shield decision.
#[derive(Debug, Clone, PartialEq)]
pub struct ShieldDecision {
    pub action: ShieldAction,
    /// The set-point to send for the next step.
    pub setpoint_rad: Joints,
    /// Whether the plan behind the set-point (intended then braking, or braking from now) was
    /// shown to keep clear. An unverified brake is still the best the shield has.
    pub verified: bool,
    /// The plan's lowest lower bound on clearance (m) while the arm moves, and at rest against
    /// the fixed world.
    pub clearance_bound_m: f64,
    /// When the plan has the arm stopped (s from now); infinite if it does not stop in
    /// `MAX_BRAKE_STEPS`.
    pub stop_time_s: f64,
}

/// What checking one plan found.
struct PlanCheck {
    clear: bool,
    bound_m: f64,
    stop_time_s: f64,
}

/// The controller's response over one step and over one piece of it.
struct Model {
    step: ControllerReach,
    piece: ControllerReach,
    kp: f64,
    /// √kp + kd: the bound on |q̈| per unit of √E.
    accel_per_speed: f64,
}

impl<const N: usize> Corrector<N> {
    /// The shield's decision for one control step (see the module's documentation).
    pub fn shield(&self, req: &ShieldRequest<N>) -> Result<ShieldDecision> {
        let p = &req.params;
        p.validate()?;
        crate::motion::check_measured_speeds(&req.obstacles, p)?;
        if p.tracking_model != TrackingModel::Pd {
            return Err(Error::invalid(
                "params.tracking_model",
                "the shield models the arm's position controller: it needs \"pd\"",
            ));
        }
        self.validate_state(&req.q0, &req.qd0, &[("setpoint_rad", Some(&req.setpoint))])?;
        let lead = req.setpoint - req.q0;
        if let Some(i) = lead
            .iter()
            .position(|d| d.abs() > p.setpoint_limit_rad + 1e-9)
        {
            return Err(Error::invalid(
                format!("setpoint_rad[{i}]"),
                format!(
                    "leads q0 by {} rad, more than setpoint_limit_rad = {}",
                    lead[i], p.setpoint_limit_rad
                ),
            ));
        }
        let model = Model {
            step: ControllerReach::of(p, p.dt_s)?,
            piece: ControllerReach::of(p, p.dt_s / PIECES_PER_STEP as f64)?,
            kp: p.controller_kp,
            accel_per_speed: p.controller_kp.sqrt()
                + 2.0 * p.controller_kp.sqrt() * p.controller_damping_ratio,
        };
        let intended = self.check_plan(req, &model, Some(lead));
        if intended.clear {
            return Ok(ShieldDecision {
                action: ShieldAction::Intended,
                setpoint_rad: Joints::of(&req.setpoint),
                verified: true,
                clearance_bound_m: intended.bound_m,
                stop_time_s: intended.stop_time_s,
            });
        }
        let braking = self.check_plan(req, &model, None);
        Ok(ShieldDecision {
            action: ShieldAction::Brake,
            setpoint_rad: Joints::of(&(req.q0 + brake(&model.step, &req.qd0))),
            verified: braking.clear,
            clearance_bound_m: braking.bound_m,
            stop_time_s: braking.stop_time_s,
        })
    }

    /// Check the plan from the request's state: `first` for one step (if given), then the
    /// braking law until stopped, then at rest.
    fn check_plan(
        &self,
        req: &ShieldRequest<N>,
        model: &Model,
        first: Option<JointVector<N>>,
    ) -> PlanCheck {
        let p = &req.params;
        let required = p.buffer_m + p.tracking_margin_m;
        let h = p.dt_s / PIECES_PER_STEP as f64;
        let (mut q, mut qd) = (req.q0, req.qd0);
        let mut bound = f64::INFINITY;
        let mut t = 0.0;
        let mut stop_time_s = f64::INFINITY;
        for k in 0..=MAX_BRAKE_STEPS {
            let stopped = qd.amax() <= STOPPED_RAD_S;
            if stopped && (k > 0 || first.is_none()) {
                stop_time_s = t;
                break;
            }
            let delta = match (k, first) {
                (0, Some(d)) => d,
                _ if k == MAX_BRAKE_STEPS => break,
                _ => brake(&model.step, &qd),
            };
            let setpoint = q + delta;
            for _ in 0..PIECES_PER_STEP {
                let d = setpoint - q;
                let q_next = q + qd * model.piece.c + d * model.piece.b;
                let qd_next = qd * model.piece.e + d * model.piece.f;
                let centre = (q + q_next) * 0.5;
                let halfwidth = JointVector::<N>::from_fn(|j, _| {
                    let accel =
                        (model.kp * d[j] * d[j] + qd[j] * qd[j]).sqrt() * model.accel_per_speed;
                    0.5 * (q_next[j] - q[j]).abs() + accel * h * h / 8.0
                });
                t += h;
                let world: Vec<WorldShape> = req
                    .obstacles
                    .iter()
                    .map(|o| o.reachable_after(t, p))
                    .collect();
                bound = bound.min(self.lower_bound(&centre, &world, &halfwidth, required));
                q = q_next;
                qd = qd_next;
            }
            if bound < required {
                return PlanCheck {
                    clear: false,
                    bound_m: bound,
                    stop_time_s,
                };
            }
        }
        // At rest: the set-point where the arm is, each joint within |q̇|/√kp of it; only what
        // does not move is checked.
        let fixed = crate::geometry::fixed_shapes(&req.obstacles);
        let halfwidth = qd.map(|v| v.abs() / model.kp.sqrt());
        bound = bound.min(self.lower_bound(&q, &fixed, &halfwidth, required));
        PlanCheck {
            clear: bound >= required && stop_time_s.is_finite(),
            bound_m: bound,
            stop_time_s,
        }
    }

    /// A lower bound on the clearance of every configuration within `halfwidth` (per joint) of
    /// `q`: each pair's exact distance at q less how far its shapes can move relative to each
    /// other there. Against the world that is Σ_j drift_j · halfwidth_j; within a self pair only
    /// the joints between its two links move one relative to the other. Pairs whose cheap
    /// lower bound (bounding spheres, a box's slabs) already clears `required` are not computed;
    /// the answer is then at most their smallest cheap bound, so it stays a lower bound.
    fn lower_bound(
        &self,
        q: &JointVector<N>,
        world: &[WorldShape],
        halfwidth: &JointVector<N>,
        required: f64,
    ) -> f64 {
        let drift = self.drift_m_per_rad();
        let moved = |joints: std::ops::Range<usize>| -> f64 {
            joints.map(|j| drift[j] * halfwidth[j]).sum()
        };
        let everything = moved(0..N);
        let frames = forward(&self.model, q);
        let shapes = self.world_shapes(&frames);
        let mut best = f64::INFINITY;
        let mut skipped = f64::INFINITY;
        let mut pair = |cheap: f64, spread: f64, exact: &dyn Fn(f64) -> Option<f64>| {
            if cheap - spread >= required {
                skipped = skipped.min(cheap - spread);
            } else {
                // None: farther apart than the cut, so this pair clears `required` too
                match exact(required + spread) {
                    Some(d) => best = best.min(d - spread),
                    None => skipped = skipped.min(required),
                }
            }
        };
        for (i, s) in self.model.shapes.iter().enumerate() {
            if s.link == 0 {
                continue; // the fixed base sits on its mount
            }
            let sphere = shapes[i].bounding_sphere();
            for w in self.model.environment.iter().chain(world) {
                let cheap = geometry::sphere_lower_bound(sphere, w.bounding_sphere())
                    .max(w.slab_lower_bound(&shapes[i]));
                pair(cheap, everything, &|cut| {
                    w.proximity(&shapes[i], cut).map(|p| p.distance_m)
                });
            }
        }
        for &(i, j) in &self.model.self_pairs {
            let (a, b) = (self.model.shapes[i].link, self.model.shapes[j].link);
            let spread = moved(a.min(b).min(N)..a.max(b).min(N)); // the eef link is rigid on the last
            let cheap = geometry::sphere_lower_bound(
                shapes[i].bounding_sphere(),
                shapes[j].bounding_sphere(),
            );
            pair(cheap, spread, &|cut| {
                geometry::capsule_capsule(&shapes[i], &shapes[j], cut).map(|p| p.distance_m)
            });
        }
        best.min(skipped)
    }
}

/// The braking law: each joint's set-point offset that stops it in one step, as far as the
/// set-point limit allows.
fn brake<const N: usize>(r: &ControllerReach, qd: &JointVector<N>) -> JointVector<N> {
    let limit = r.setpoint_limit_rad;
    qd.map(|v| (-r.e * v / r.f).clamp(-limit, limit))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RobotModel;

    /// The lower bound of a joint box holds for configurations sampled in it (corners
    /// included), by the exact clearance of each: the self pairs' spread too.
    #[test]
    fn the_lower_bound_holds_for_every_configuration_in_the_box() {
        let c = Corrector::new(RobotModel::<7>::shipped().expect("model")).expect("corrector");
        let home = c.model().home;
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut uniform = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..100 {
            let centre = home + JointVector::<7>::from_fn(|_, _| 0.4 * uniform() - 0.2);
            let halfwidth = JointVector::<7>::from_fn(|_, _| 0.05 * uniform());
            let bound = c.lower_bound(&centre, &[], &halfwidth, 0.018);
            let mut lowest = f64::INFINITY;
            for k in 0..32 {
                let corner = k < 16;
                let q = centre
                    + JointVector::<7>::from_fn(|j, _| {
                        let u = if corner {
                            f64::from(u8::from((k >> (j % 4)) & 1 == 1))
                        } else {
                            uniform()
                        };
                        halfwidth[j] * (2.0 * u - 1.0)
                    });
                lowest = lowest.min(c.clearance(&q, &[], 10.0).min_distance_m);
            }
            assert!(lowest >= bound - 1e-12, "{lowest} < bound {bound}");
        }
    }
}
