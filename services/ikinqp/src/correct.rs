//! One correction: reference, the 10-step QP rollout, exact verification of every point,
//! shrink-or-truncate, and the failsafe.

use std::borrow::Cow;

use serde::Serialize;

use crate::clearance::{Clearance, PairOther};
use crate::error::{Error, Result};
use crate::geometry::{Proximity, WorldShape};
use crate::kinematics::{frame_jacobian, point_jacobian};
use crate::model::RobotModel;
use crate::params::Params;
use crate::params::TrackingModel;
use crate::pose::{Pose, PoseReference, PoseResidual, Proposal};
use crate::qp::limits::collision;
use crate::qp::limits::controller_reach::ControllerReach;
use crate::qp::limits::{joint_position, joint_velocity};
use crate::qp::solve::{Method, solve};
use crate::qp::{Constraint, Problem, objective};
use crate::reference::Reference;
use crate::verify::{
    Accepted, PositionLimits, Refusal, Side, StepCheck, Verdict, required_clearance_m, verify_step,
};
use crate::{JointVector, Joints};

/// How far the measured start may lie outside a joint's range (MuJoCo limits are soft).
pub const START_LIMIT_TOLERANCE_RAD: f64 = 0.05;
/// A measured start velocity beyond this multiple of a joint's velocity limit is not a
/// measurement of this arm: refused. Between 1 and this multiple the plan brakes as hard as the
/// controller allows, and its first points may still exceed the limit.
pub const START_VELOCITY_FACTOR: f64 = 2.0;
/// Largest |joint position| a request may carry (rad), also on unlimited joints.
pub const MAX_ABS_JOINT_RAD: f64 = 100.0;

/// A validated correction request.
#[derive(Debug, Clone)]
pub struct Request<const N: usize = 7> {
    pub q0: JointVector<N>,
    pub qd0: JointVector<N>,
    /// The policy's proposal: a joint target q1, or a pose of the end effector.
    pub proposal: Proposal<N>,
    pub q_last_safe: Option<JointVector<N>>,
    /// Obstacles besides the model's fixed environment.
    /// Shared: a service passes the scene it holds, never a copy.
    pub obstacles: std::sync::Arc<[WorldShape]>,
    pub params: Params,
}

impl<const N: usize> Request<N> {
    /// Whether an obstacle carries a velocity (then each step is planned against where it can
    /// be, SAFE-14).
    pub fn has_moving_obstacles(&self) -> bool {
        self.obstacles.iter().any(WorldShape::is_moving)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Every step solved and verified.
    Ok,
    /// A step failed its exact check even after shrinking: the trajectory stops early.
    Truncated,
    /// The start was inside the buffer: the trajectory heads for a failsafe configuration.
    Failsafe,
    /// A moving obstacle made the arm give way (SAFE-14): either it can come within the buffer
    /// during the first step whatever the arm does, and the trajectory retreats along the
    /// greatest gain in clearance from it, no point closer to where anything can be during
    /// its step than the step's start was ([`Target::Retreat`]); or, moving at
    /// `yield_min_speed_m_s` or more, it cut the policy's plan to fewer than
    /// `yield_below_steps` certified steps, and the arm holds ([`Target::Hold`]) where that is
    /// certified for longer, or else backs away along the same gradient, every point keeping
    /// the buffer, where that is certified as long ([`Target::Retreat`]).
    Evading,
}

/// What the trajectory heads for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    Policy,
    LastSafe,
    PresetLeft,
    PresetCenter,
    PresetRight,
    /// Away from a moving obstacle ([`Status::Evading`]).
    Retreat,
    /// Where the arm is, waiting for a moving obstacle to pass ([`Status::Evading`]).
    Hold,
}

/// One trajectory point with its certificate: the exact minimum distance at q.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Point {
    pub t_s: f64,
    pub q_rad: Joints,
    /// The velocity at the point (the step's u for `velocity`; the predicted joint velocity for
    /// `pd`).
    pub qd_rad_s: Joints,
    /// The set-point to command for the step that ends at this point (= q_rad for `velocity`;
    /// for `pd` the controller input that makes the arm arrive at q_rad).
    pub setpoint_rad: Joints,
    pub min_distance_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Correction {
    pub status: Status,
    pub target: Target,
    pub points: Vec<Point>,
    /// Minimum over all returned points.
    pub min_distance_m: f64,
    /// The pair that set the first point's minimum distance, e.g. `eef|table`.
    pub closest_pair: String,
    /// Why the trajectory ends before its last step: the pair whose clearance stopped it
    /// (`eef|red`) or the joint limit it would have crossed (`joint A1 upper limit`). Empty
    /// when every step was certified.
    pub stopped_by: String,
    /// Steps whose solution differs from plain tracking (a limit was active or a step shrank).
    pub corrected_steps: u32,
    /// Steps that needed a QP solver (the others: the clamped optimum satisfied every row).
    pub solver_steps: u32,
    /// Halvings of a step after its exact check failed.
    pub shrinks: u32,
    /// Steps where both solvers failed and the step held still.
    pub held_steps: u32,
    /// The tube around the points ([`crate::kinematics::drift_bound_m_per_rad`]): a measured
    /// configuration q with Σ_j drift_m_per_rad[j] |q_j − point.q_rad[j]| = D has a clearance of
    /// at least point.min_distance_m − D in the corrector's model (against the world, shapes
    /// move at most D; within a self pair, seen from the nearer link, the farther one moves at
    /// most D). What a worker checks the measured state against, with no other geometry.
    pub drift_m_per_rad: Joints,
    /// For a pose proposal: how far the last point's end effector lies from the target, and
    /// whether that is within the tolerances (a target out of reach gets the nearest certified
    /// motion). None for a joint target.
    pub pose_error: Option<PoseResidual>,
}

/// One step's inputs: the configuration q with its clearance, the previous step's velocity, the
/// reference (q_ref, qd_ref) at the end of the step, and whether the correction is a failsafe.
#[derive(Debug, Clone, Copy)]
pub struct Step<'a, const N: usize> {
    pub q: &'a JointVector<N>,
    /// The joint velocity at q (the controller's momentum, for `pd`).
    pub qd: &'a JointVector<N>,
    /// The controller's one-step response (`pd`; None for the velocity model), computed once
    /// per correction.
    pub reach: Option<&'a ControllerReach>,
    pub u_prev: &'a JointVector<N>,
    pub here: &'a Clearance,
    pub q_ref: &'a JointVector<N>,
    pub qd_ref: &'a JointVector<N>,
    /// A pose plan's reference pose at the end of the step: then the end effector tracks it
    /// (the task term) instead of the joints tracking q_ref.
    pub pose_ref: Option<&'a Pose>,
    pub failsafe: bool,
}

/// The corrector: a robot model plus the algorithm.
#[derive(Debug, Clone)]
pub struct Corrector<const N: usize = 7> {
    pub(crate) model: RobotModel<N>,
    /// `drift_bound_m_per_rad` of the model, computed once.
    drift_m_per_rad: Joints,
}

impl<const N: usize> Corrector<N> {
    /// Build a corrector; fails if a failsafe preset is not itself safe.
    pub fn new(model: RobotModel<N>) -> Result<Self> {
        let drift_m_per_rad = Joints::of(&crate::kinematics::drift_bound_m_per_rad(&model));
        let c = Self {
            model,
            drift_m_per_rad,
        };
        let buffer = c.default_params().buffer_m;
        for (name, q) in [
            ("left", c.model.failsafe.left),
            ("center", c.model.failsafe.center),
            ("right", c.model.failsafe.right),
        ] {
            let clear = c.clearance(&q, &[], buffer);
            if clear.min_distance_m < buffer {
                return Err(Error::Model(format!(
                    "failsafe preset {name} is not safe: min distance {} m ({})",
                    clear.min_distance_m,
                    c.pair_name(clear.min_pair, &[])
                )));
            }
        }
        Ok(c)
    }

    pub fn model(&self) -> &RobotModel<N> {
        &self.model
    }

    /// World-frame collision capsules of every robot shape at `frames`
    /// ([`RobotModel::world_shapes`]).
    pub fn world_shapes(
        &self,
        frames: &[nalgebra::Isometry3<f64>],
    ) -> Vec<crate::geometry::Capsule> {
        self.model.world_shapes(frames)
    }

    /// Exact clearance at q against the fixed environment plus `obstacles`
    /// ([`RobotModel::clearance`]).
    pub fn clearance(
        &self,
        q: &JointVector<N>,
        obstacles: &[WorldShape],
        influence_m: f64,
    ) -> Clearance {
        self.model.clearance(q, obstacles, influence_m)
    }

    /// Human-readable name of a clearance's closest pair, e.g. `eef|table`
    /// ([`RobotModel::pair_name`]).
    pub fn pair_name(&self, pair: Option<(usize, PairOther)>, obstacles: &[WorldShape]) -> String {
        self.model.pair_name(pair, obstacles)
    }

    /// The model's [`crate::kinematics::drift_bound_m_per_rad`] (m per rad of each joint).
    pub fn drift_m_per_rad(&self) -> &[f64] {
        &self.drift_m_per_rad
    }

    /// What a request that sets nothing gets: the safe configuration for this robot (its
    /// controller's model, `tracking_model = "pd"` for a position-controlled arm).
    pub fn default_params(&self) -> Params {
        Params::for_controller(&self.model.controller)
    }

    /// Where a rollout from the measured start `q0` may put each joint (SAFE-2): its range, or
    /// up to `q0` where the start lies outside it.
    pub fn position_limits(&self, q0: &JointVector<N>) -> PositionLimits<N> {
        PositionLimits {
            lower: self.model.lower_rad().inf(q0),
            upper: self.model.upper_rad().sup(q0),
        }
    }

    pub(crate) fn within_limits(&self, q: &JointVector<N>, tol: f64) -> bool {
        let (lo, hi) = (self.model.lower_rad(), self.model.upper_rad());
        (0..q.len()).all(|i| q[i] >= lo[i] - tol && q[i] <= hi[i] + tol)
    }

    /// Validate a request's joint vectors against the model.
    pub fn validate(&self, req: &Request<N>) -> Result<()> {
        req.params.validate()?;
        crate::motion::check_measured_speeds(&req.obstacles, &req.params)?;
        let qd1 = req.params.qd1_rad_s.len();
        if qd1 != 0 && qd1 != N {
            return Err(Error::invalid(
                "params.qd1_rad_s",
                format!("expected {N} values (one per joint) or none, got {qd1}"),
            ));
        }
        let q1 = match &req.proposal {
            Proposal::Joints(q1) => Some(q1),
            Proposal::Pose(_) => {
                let p = &req.params;
                if p.w_velocity + p.w_smooth <= 0.0 {
                    return Err(Error::invalid(
                        "params.w_velocity",
                        "a pose proposal leaves the arm's null space to w_velocity + w_smooth, which must be > 0",
                    ));
                }
                if p.w_pose_position + p.w_pose_orientation <= 0.0 {
                    return Err(Error::invalid(
                        "params.w_pose_position",
                        "a pose proposal needs w_pose_position + w_pose_orientation > 0",
                    ));
                }
                None
            }
        };
        self.validate_state(
            &req.q0,
            &req.qd0,
            &[
                ("q1_rad", q1),
                ("q_last_safe_rad", req.q_last_safe.as_ref()),
            ],
        )
    }

    /// Validate a measured start (q0, qd0) and the request's other joint positions: finite,
    /// within ±`MAX_ABS_JOINT_RAD`, the start within its joints' ranges (give or take
    /// `START_LIMIT_TOLERANCE_RAD`) and velocities (up to `START_VELOCITY_FACTOR`); the error
    /// names the field.
    pub(crate) fn validate_state(
        &self,
        q0: &JointVector<N>,
        qd0: &JointVector<N>,
        others: &[(&str, Option<&JointVector<N>>)],
    ) -> Result<()> {
        let start = [("q0_rad", Some(q0)), ("qd0_rad_s", Some(qd0))];
        for &(name, v) in start.iter().chain(others) {
            if let Some(i) = v.and_then(|v| v.iter().position(|x| !x.is_finite())) {
                return Err(Error::invalid(format!("{name}[{i}]"), "must be finite"));
            }
            if name != "qd0_rad_s"
                && let Some(i) = v.and_then(|v| v.iter().position(|x| x.abs() > MAX_ABS_JOINT_RAD))
            {
                return Err(Error::invalid(
                    format!("{name}[{i}]"),
                    format!("must be in [-{MAX_ABS_JOINT_RAD}, {MAX_ABS_JOINT_RAD}] rad"),
                ));
            }
        }
        let vmax = self.model.velocity_limit_rad_s();
        if let Some(i) = (0..N).find(|&i| qd0[i].abs() > START_VELOCITY_FACTOR * vmax[i]) {
            return Err(Error::invalid(
                format!("qd0_rad_s[{i}]"),
                format!(
                    "{} rad/s is beyond {START_VELOCITY_FACTOR} x joint {}'s velocity limit {} rad/s",
                    qd0[i], self.model.joints[i].name, vmax[i]
                ),
            ));
        }
        let (lo, hi) = (self.model.lower_rad(), self.model.upper_rad());
        if let Some(i) = (0..N).find(|&i| {
            q0[i] < lo[i] - START_LIMIT_TOLERANCE_RAD || q0[i] > hi[i] + START_LIMIT_TOLERANCE_RAD
        }) {
            return Err(Error::invalid(
                format!("q0_rad[{i}]"),
                format!(
                    "{} is outside joint {} range [{}, {}]",
                    q0[i], self.model.joints[i].name, lo[i], hi[i]
                ),
            ));
        }
        Ok(())
    }

    /// The QP of one step (see [`Step`]).
    pub fn step_problem(&self, p: &Params, step: &Step<'_, N>) -> Problem<N> {
        let Step {
            q,
            qd,
            reach,
            u_prev,
            here,
            q_ref,
            qd_ref,
            pose_ref,
            failsafe,
        } = *step;
        let dt = p.dt_s;
        let track = match pose_ref {
            None => objective::position_tracking(p.w_position, dt, q, q_ref),
            Some(goal) => {
                let eef = self.model.eef_link();
                let error = goal.error_from(&Pose::of(&here.frames[eef]));
                let jac = frame_jacobian(&self.model, &here.frames, eef);
                objective::pose_tracking(p.w_pose_position, p.w_pose_orientation, dt, &jac, &error)
            }
        };
        let objective = track
            + objective::velocity_tracking(p.w_velocity, qd_ref)
            + objective::velocity_tracking(p.w_smooth, u_prev);
        let (lower, upper) = (self.model.lower_rad(), self.model.upper_rad());
        let shaping = collision::Shaping {
            target_m: p.buffer_m + p.linearization_margin_m + p.tracking_margin_m,
            gain: p.collision_gain,
            retreat_m: if failsafe { p.failsafe_retreat_m } else { 0.0 },
        };
        let limits = [
            Some(Constraint::Bounds(joint_position::bounds(
                q,
                &lower,
                &upper,
                p.joint_limit_margin_rad,
                dt,
            ))),
            Some(Constraint::Bounds(joint_velocity::bounds(
                &self.model.velocity_limit_rad_s(),
            ))),
            reach.map(|r| Constraint::Reach(r.bounds(qd))),
            Some(Constraint::Rows(collision::rows(
                &self.model,
                &here.frames,
                &here.close,
                shaping,
                dt,
            ))),
        ];
        Problem::new(objective, limits.into_iter().flatten())
    }

    /// Correct one proposal. The returned points all satisfy the buffer (in failsafe mode: they
    /// never get closer than the start), the joint position and velocity limits.
    pub fn correct(&self, req: &Request<N>) -> Result<Correction> {
        self.correct_until(req, &|| true)
    }

    /// A bound on the exact distance queries one correction may make: steps × attempts per
    /// step × (robot shapes × world boxes + self pairs). With a moving obstacle each step also
    /// takes its start's clearance against the step's world, and giving way may roll out twice
    /// more (holding still, backing away). Services refuse requests above their budget before
    /// solving.
    pub fn work_units(&self, req: &Request<N>) -> u64 {
        let p = &req.params;
        let world = (self.model.environment.len() + req.obstacles.len()) as u64;
        let pairs = self.model.shapes.len() as u64 * world + self.model.self_pairs.len() as u64;
        let plain = (p.steps() as u64 + 1) * (u64::from(p.max_shrinks) + 1) * pairs;
        if req.has_moving_obstacles() {
            3 * (plain + (p.steps() as u64 + 1) * pairs)
        } else {
            plain
        }
    }

    /// [`Corrector::correct`], asking `keep_going` before every step and every exact check;
    /// when it says no, the correction ends with [`Error::Deadline`] (the library has no clock:
    /// the caller's closure has).
    pub fn correct_until(
        &self,
        req: &Request<N>,
        keep_going: &dyn Fn() -> bool,
    ) -> Result<Correction> {
        self.validate(req)?;
        let p = &req.params;
        let start = self.clearance(&req.q0, &req.obstacles, p.influence_m);
        let pose = match &req.proposal {
            Proposal::Pose(target) => Some(target.resolve(&self.model, &start.frames)),
            Proposal::Joints(_) => None,
        };
        let mut out = self.correct_from(req, start, pose, keep_going)?;
        if let (Some(goal), Some(last)) = (pose, out.points.last()) {
            let q = JointVector::<N>::from_column_slice(&last.q_rad);
            let frames = crate::kinematics::forward(&self.model, &q);
            let at = Pose::of(&frames[self.model.eef_link()]);
            out.pose_error = Some(PoseResidual::of(
                &goal,
                &at,
                p.pose_tolerance_m,
                p.pose_tolerance_rad,
            ));
        }
        Ok(out)
    }

    /// [`Corrector::correct_until`] from the start's clearance, `pose` the resolved target of a
    /// pose proposal.
    fn correct_from(
        &self,
        req: &Request<N>,
        start: Clearance,
        pose: Option<Pose>,
        keep_going: &dyn Fn() -> bool,
    ) -> Result<Correction> {
        let p = &req.params;
        let failsafe = start.min_distance_m < p.buffer_m;
        let plan = if failsafe {
            let (goal, target) = self.choose_failsafe(req, &start.frames);
            Plan {
                goal,
                target,
                failsafe,
                pose: None,
            }
        } else {
            Plan {
                // a pose plan's joints track no target: its task term moves them
                goal: match req.proposal {
                    Proposal::Joints(q1) => q1,
                    Proposal::Pose(_) => req.q0,
                },
                target: Target::Policy,
                failsafe,
                pose,
            }
        };
        // Only with a moving obstacle may more rollouts (giving way) need the start again.
        let again = req.has_moving_obstacles().then(|| start.clone());
        let Rollout {
            correction: out,
            cut_by,
        } = self.rollout(req, start, &plan, keep_going)?;
        // An obstacle moving at `yield_min_speed_m_s` or more cut the policy's plan short, but
        // not at once: give way to it. Where holding still is certified for longer, hold (the
        // arm waits for the obstacle to pass); else where backing away from it is certified as
        // long, back away now, before the obstacle leaves no step at all. One standing still,
        // or the fixed world, would not pass: the plan stays as it is.
        let short = (out.points.len() - 1) < p.yield_below_steps as usize;
        let passing = cut_by
            .and_then(|i| req.obstacles[i].speed_m_s())
            .is_some_and(|v| v >= p.yield_min_speed_m_s);
        if let Some(start) = again.as_ref().filter(|_| {
            !failsafe && out.status == Status::Truncated && out.points.len() > 1 && short && passing
        }) {
            return self.give_way(req, start, out, keep_going);
        }
        let Some(start) = again.filter(|_| !failsafe && out.points.len() == 1) else {
            return Ok(out);
        };
        // Not one step was certified. Where that is because a moving obstacle can be within the
        // buffer of the arm holding still, waiting is no answer: retreat from it.
        let first = self.step_world(req, 0);
        let held = self.clearance(&req.q0, &first, p.influence_m);
        if held.min_distance_m >= p.buffer_m {
            return Ok(out);
        }
        let Some(goal) = self.retreat_goal(req, &first) else {
            return Ok(out);
        };
        let plan = Plan {
            goal,
            target: Target::Retreat,
            failsafe: true,
            pose: None,
        };
        let mut evade = self.rollout(req, start, &plan, keep_going)?.correction;
        evade.status = Status::Evading;
        Ok(evade)
    }

    /// The policy's plan `out`, cut short by a passing obstacle, or what gives way to it
    /// instead: holding still where that is certified for longer, else backing away along the
    /// gradient of the distance to the nearest moving obstacle (every point keeping the buffer)
    /// where that is certified as long; both `evading`.
    fn give_way(
        &self,
        req: &Request<N>,
        start: &Clearance,
        out: Correction,
        keep_going: &dyn Fn() -> bool,
    ) -> Result<Correction> {
        let hold = Plan {
            goal: req.q0,
            target: Target::Hold,
            failsafe: false,
            pose: None,
        };
        let mut hold = self
            .rollout(req, start.clone(), &hold, keep_going)?
            .correction;
        if hold.points.len() > out.points.len() {
            hold.status = Status::Evading;
            return Ok(hold);
        }
        let Some(goal) = self.retreat_goal(req, &self.step_world(req, 0)) else {
            return Ok(out);
        };
        let away = Plan {
            goal,
            target: Target::Retreat,
            failsafe: false,
            pose: None,
        };
        let mut away = self
            .rollout(req, start.clone(), &away, keep_going)?
            .correction;
        if away.points.len() < out.points.len() {
            return Ok(out);
        }
        away.status = Status::Evading;
        Ok(away)
    }

    /// The world during step k, from k·dt to (k+1)·dt: every moving obstacle by its enclosure
    /// over that interval ([`crate::motion::step_enclosures`]), the others as they are.
    pub fn step_world<'r>(&self, req: &'r Request<N>, k: usize) -> Cow<'r, [WorldShape]> {
        if !req.has_moving_obstacles() {
            return Cow::Borrowed(&req.obstacles);
        }
        Cow::Owned(crate::motion::step_enclosures(
            &req.obstacles,
            &req.params,
            k,
        ))
    }

    /// Where to retreat from the moving obstacle nearest to q0 during the first step: q0 moved
    /// along the gradient of that pair's distance (the greatest gain in clearance), the joint
    /// that moves most by `retreat_step_rad`, inside the joint limits. None when no moving
    /// obstacle is near enough to have a gradient.
    pub(crate) fn retreat_goal(
        &self,
        req: &Request<N>,
        first: &[WorldShape],
    ) -> Option<JointVector<N>> {
        let p = &req.params;
        let frames = crate::kinematics::forward(&self.model, &req.q0);
        let shapes = self.world_shapes(&frames);
        let mut nearest: Option<(usize, Proximity)> = None;
        for (i, s) in shapes.iter().enumerate() {
            for o in first.iter().filter(|o| o.is_moving()) {
                if let Some(prox) = o.proximity(s, p.influence_m)
                    && nearest.is_none_or(|(_, n)| prox.distance_m < n.distance_m)
                {
                    nearest = Some((self.model.shapes[i].link, prox));
                }
            }
        }
        let (link, prox) = nearest?;
        // the normal points from the arm to the obstacle: moving the arm's point against it
        // gains distance fastest
        let jacobian = point_jacobian(&self.model, &frames, link, &prox.point1);
        let ascent = -(prox.normal.transpose() * jacobian).transpose();
        let largest = ascent.amax();
        if largest.is_nan() || largest <= 1e-9 {
            return None;
        }
        let step = ascent * (p.retreat_step_rad / largest);
        let (lo, hi) = (self.model.lower_rad(), self.model.upper_rad());
        let margin = p.joint_limit_margin_rad;
        Some((req.q0 + step).zip_zip_map(&lo, &hi, |v, lo, hi| {
            v.clamp(lo + margin, (hi - margin).max(lo + margin))
        }))
    }

    /// The rollout towards `plan.goal` from the request's start (`start`: its clearance).
    fn rollout(
        &self,
        req: &Request<N>,
        start: Clearance,
        plan: &Plan<N>,
        keep_going: &dyn Fn() -> bool,
    ) -> Result<Rollout> {
        let p = &req.params;
        let dt = p.dt_s;
        let failsafe = plan.failsafe;
        let moving = req.has_moving_obstacles();
        let reference = reference(req, plan);
        let pose_reference = self.pose_reference(p, plan, &start);
        let velocity = joint_velocity::bounds(&self.model.velocity_limit_rad_s());
        let mut out = self.started(req, &start, plan);
        let reach = controller(p)?;
        let limits = self.position_limits(&req.q0);
        let mut q = req.q0;
        let mut qd = req.qd0;
        // qd0 is finite and the limits positive (validated), so the clamp cannot panic.
        let mut u_prev = req
            .qd0
            .zip_zip_map(&velocity.lower, &velocity.upper, |v, lo, hi| {
                v.clamp(lo, hi)
            });
        let mut here = start;
        let mut cut_by = None;
        for k in 0..p.steps() {
            let t_next = (k + 1) as f64 * dt;
            if !keep_going() {
                return Err(Error::Deadline {
                    steps_done: k,
                    steps: p.steps(),
                });
            }
            // With moving obstacles each step plans and checks against where they can be
            // during it; the start's clearance is then taken against that too.
            let world = self.step_world(req, k);
            let world: &[WorldShape] = &world;
            if moving {
                here = self.clearance(&q, world, p.influence_m);
            }
            let (q_ref, qd_ref, pose_ref) =
                references_at(&reference, pose_reference.as_ref(), t_next);
            let step = Step {
                q: &q,
                qd: &qd,
                reach: reach.as_ref(),
                u_prev: &u_prev,
                here: &here,
                q_ref: &q_ref,
                qd_ref: &qd_ref,
                pose_ref: pose_ref.as_ref(),
                failsafe,
            };
            let verdict = self.solve_step(p, k, &step, world, &limits, keep_going, &mut out)?;
            let Accepted {
                u,
                q: q_next,
                clearance: next,
                ..
            } = match verdict {
                Verdict::Passed(accepted) => accepted,
                Verdict::Failed(refused) => {
                    if !failsafe {
                        out.status = Status::Truncated;
                    }
                    if let Refusal::Clearance(c) = &refused {
                        cut_by = self.obstacle_of(c.min_pair, req.obstacles.len());
                    }
                    out.stopped_by = self.refusal_name(&refused, &req.obstacles);
                    break;
                }
            };
            let (qd_next, setpoint) = match &reach {
                Some(r) => {
                    let delta = r.setpoint_offset(&u, &qd);
                    (r.next_velocity(&qd, &delta), q + delta)
                }
                None => (u, q_next),
            };
            out.points.push(point(
                t_next,
                &q_next,
                &qd_next,
                &setpoint,
                next.min_distance_m,
            ));
            out.min_distance_m = out.min_distance_m.min(next.min_distance_m);
            q = q_next;
            qd = qd_next;
            u_prev = u;
            here = next;
        }
        Ok(Rollout {
            correction: out,
            cut_by,
        })
    }

    /// A pose plan's reference: from the end effector's pose at the start (`start`: its
    /// clearance, with the frames) to the plan's target over `t1_s`.
    fn pose_reference(
        &self,
        p: &Params,
        plan: &Plan<N>,
        start: &Clearance,
    ) -> Option<PoseReference> {
        plan.pose.map(|goal| PoseReference {
            start: Pose::of(&start.frames[self.model.eef_link()]),
            goal,
            t1_s: p.t1_s,
            interpolate: p.interpolate,
        })
    }

    /// Step `k`'s QP solved and its answer verified exactly (halved until it passes, else
    /// refused), counted in `out` (solver, held, shrunk and corrected steps).
    #[allow(clippy::too_many_arguments)]
    fn solve_step(
        &self,
        p: &Params,
        k: usize,
        step: &Step<'_, N>,
        world: &[WorldShape],
        limits: &PositionLimits<N>,
        keep_going: &dyn Fn() -> bool,
        out: &mut Correction,
    ) -> Result<Verdict<N>> {
        let problem = self.step_problem(p, step);
        let objective = problem.objective;
        let Some(solution) = solve(&problem) else {
            return Err(Error::Numeric {
                step: k,
                reason: "the step's QP has a non-finite number or an empty box".into(),
            });
        };
        match solution.method {
            Method::Clamped => {}
            Method::ActiveSet | Method::Clarabel => out.solver_steps += 1,
            Method::Hold => out.held_steps += 1,
        }
        let mut corrected = objective
            .minimiser()
            .is_none_or(|free| (solution.u - free).amax() > 1e-9);
        // Exact verification; halve the step until it passes, else truncate.
        let check = StepCheck {
            step: k,
            q: step.q,
            u: solution.u,
            brake: problem.bounds.nearest_to_zero(),
            required_m: required_clearance_m(p, step.here, step.failsafe),
            obstacles: world,
            limits,
        };
        let verdict = verify_step(&self.model, p, &check, keep_going)?;
        let shrinks = match &verdict {
            Verdict::Passed(a) => a.shrinks,
            Verdict::Failed(_) => p.max_shrinks,
        };
        out.shrinks += shrinks;
        corrected |= shrinks > 0;
        out.corrected_steps += u32::from(corrected);
        Ok(verdict)
    }

    /// A rollout's reply before its first step: the start point, its clearance, no steps yet.
    fn started(&self, req: &Request<N>, start: &Clearance, plan: &Plan<N>) -> Correction {
        Correction {
            status: if plan.failsafe {
                Status::Failsafe
            } else {
                Status::Ok
            },
            target: plan.target,
            points: vec![point(0.0, &req.q0, &req.qd0, &req.q0, start.min_distance_m)],
            min_distance_m: start.min_distance_m,
            closest_pair: self.pair_name(start.min_pair, &req.obstacles),
            stopped_by: String::new(),
            corrected_steps: 0,
            solver_steps: 0,
            shrinks: 0,
            held_steps: 0,
            drift_m_per_rad: self.drift_m_per_rad,
            pose_error: None,
        }
    }

    /// What stopped a rollout, as its reply's `stopped_by` names it.
    fn refusal_name(&self, refused: &Refusal, obstacles: &[WorldShape]) -> String {
        match refused {
            Refusal::Clearance(c) => self.pair_name(c.min_pair, obstacles),
            Refusal::JointLimit { joint, side } => {
                let side = match side {
                    Side::Lower => "lower",
                    Side::Upper => "upper",
                };
                format!("joint {} {side} limit", self.model.joints[*joint].name)
            }
        }
    }

    /// The request's obstacle (its index among `count`) on the world side of a clearance's
    /// closest pair; None for the fixed environment, the arm itself or no pair.
    fn obstacle_of(&self, pair: Option<(usize, PairOther)>, count: usize) -> Option<usize> {
        let Some((_, PairOther::World(w))) = pair else {
            return None;
        };
        w.checked_sub(self.model.environment.len())
            .filter(|&i| i < count)
    }
}

/// A rollout's trajectory and, where a step failed its check, the request's obstacle that the
/// closest pair of its last version tried was against (None: the fixed world or the arm).
struct Rollout {
    correction: Correction,
    cut_by: Option<usize>,
}

/// What a rollout heads for, and whether as a failsafe (no point closer than its step's start
/// where that is inside the buffer, pairs inside the band moving apart).
struct Plan<const N: usize> {
    goal: JointVector<N>,
    target: Target,
    failsafe: bool,
    /// A pose proposal's target (world frame): the end effector tracks it from the start
    /// pose ([`PoseReference`]), and the joints track no goal.
    pose: Option<Pose>,
}

impl Status {
    /// The name the JSON reply gives it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ok => "ok",
            Self::Truncated => "truncated",
            Self::Failsafe => "failsafe",
            Self::Evading => "evading",
        }
    }
}

impl Target {
    /// The name the JSON reply gives it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Policy => "policy",
            Self::LastSafe => "last_safe",
            Self::PresetLeft => "preset_left",
            Self::PresetCenter => "preset_center",
            Self::PresetRight => "preset_right",
            Self::Retreat => "retreat",
            Self::Hold => "hold",
        }
    }
}

/// The controller model of `tracking_model = "pd"`.
fn controller(p: &Params) -> Result<Option<ControllerReach>> {
    match p.tracking_model {
        TrackingModel::Velocity => Ok(None),
        TrackingModel::Pd => ControllerReach::of(p, p.dt_s).map(Some),
    }
}

/// The reference the rollout tracks: from the start state to the plan's goal at `qd1_rad_s`
/// (zero when not given) by `t1_s`.
fn reference<const N: usize>(req: &Request<N>, plan: &Plan<N>) -> Reference<N> {
    let p = &req.params;
    let qd1 = if p.qd1_rad_s.is_empty() {
        JointVector::<N>::zeros()
    } else {
        JointVector::<N>::from_column_slice(&p.qd1_rad_s)
    };
    Reference::new(req.q0, req.qd0, plan.goal, qd1, p.t1_s, p.interpolate)
}

/// The references a rollout tracks at `t_s`: (q_ref, q̇_ref), and for a pose plan the pose;
/// then the joints track no position, and the velocity term, at 0, damps the task's null space.
fn references_at<const N: usize>(
    joints: &Reference<N>,
    pose: Option<&PoseReference>,
    t_s: f64,
) -> (JointVector<N>, JointVector<N>, Option<Pose>) {
    let (q_ref, qd_ref) = joints.at(t_s);
    match pose {
        None => (q_ref, qd_ref, None),
        Some(r) => (q_ref, JointVector::<N>::zeros(), Some(r.at(t_s))),
    }
}

fn point<const N: usize>(
    t_s: f64,
    q: &JointVector<N>,
    qd: &JointVector<N>,
    setpoint: &JointVector<N>,
    min_distance_m: f64,
) -> Point {
    Point {
        t_s,
        q_rad: Joints::of(q),
        qd_rad_s: Joints::of(qd),
        setpoint_rad: Joints::of(setpoint),
        min_distance_m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `name` is what serde writes, for every status and target.
    #[test]
    fn names_are_the_json_replys() {
        let json = |v: serde_json::Value| v.as_str().map(str::to_owned).expect("a name");
        for s in [
            Status::Ok,
            Status::Truncated,
            Status::Failsafe,
            Status::Evading,
        ] {
            assert_eq!(s.name(), json(serde_json::json!(s)));
        }
        for t in [
            Target::Policy,
            Target::LastSafe,
            Target::PresetLeft,
            Target::PresetCenter,
            Target::PresetRight,
            Target::Retreat,
            Target::Hold,
        ] {
            assert_eq!(t.name(), json(serde_json::json!(t)));
        }
    }
}
