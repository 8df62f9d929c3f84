//! The active-set solver against clarabel on the corrector's own step problems: starts beside
//! boxes placed within a few cm of the arm, proposals pushing into them, both tracking models.

use ikinqp::correct::Step;
use ikinqp::geometry::{BoxShape, WorldShape};
use ikinqp::kinematics::forward;
use ikinqp::model::box_pose;
use ikinqp::params::TrackingModel;
use ikinqp::qp::active_set::solve_active_set;
use ikinqp::qp::limits::controller_reach::ControllerReach;
use ikinqp::qp::solve::{FEASIBILITY_TOL, solve_clarabel};
use ikinqp::{Corrector, Params};
use nalgebra::Vector3;

/// The shipped arms have 7 joints.
type JointVector = ikinqp::JointVector<7>;
type RobotModel = ikinqp::RobotModel<7>;

/// A small deterministic generator (the test must not depend on a crate's stream).
struct Lcg(u64);

impl Lcg {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

#[test]
fn active_set_matches_clarabel_on_contact_rich_steps() {
    let c = Corrector::new(RobotModel::shipped().expect("model")).expect("corrector");
    let mut rng = Lcg(7);
    let (mut compared, mut with_rows_active, mut infeasible) = (0, 0, 0);
    for trial in 0..2000 {
        let model = if trial % 2 == 0 {
            TrackingModel::Pd
        } else {
            TrackingModel::Velocity
        };
        let p = Params {
            tracking_model: model,
            ..Params::default()
        };
        let q = c.model().home + JointVector::from_fn(|_, _| rng.uniform(-0.4, 0.4));
        let qd = JointVector::from_fn(|_, _| rng.uniform(-0.5, 0.5));
        // a box 2-6 cm from a random link's origin, on a random side
        let frames = forward(c.model(), &q);
        let link = 2 + (rng.uniform(0.0, 6.0) as usize);
        let origin = frames[link].translation.vector;
        let side = Vector3::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
        )
        .normalize();
        let half = Vector3::new(0.05, 0.05, 0.05);
        let center = origin + side * rng.uniform(0.13, 0.18);
        let obstacles = vec![WorldShape::Box(BoxShape::new(
            "box".into(),
            box_pose(center.into(), [1.0, 0.0, 0.0, 0.0]),
            half,
        ))];
        let here = c.clearance(&q, &obstacles, p.influence_m);
        if here.min_distance_m < p.buffer_m {
            continue;
        }
        // the proposal pushes the link towards the box: a large step in a random direction
        let q_ref = q + JointVector::from_fn(|_, _| rng.uniform(-0.2, 0.2));
        let zero = JointVector::zeros();
        let reach = ControllerReach::new(
            p.controller_kp,
            p.controller_damping_ratio,
            p.setpoint_limit_rad,
            p.dt_s,
        )
        .expect("controller");
        let step = Step {
            q: &q,
            qd: &qd,
            reach: (model == TrackingModel::Pd).then_some(&reach),
            u_prev: &qd,
            here: &here,
            q_ref: &q_ref,
            qd_ref: &zero,
            pose_ref: None,
            failsafe: false,
        };
        let problem = c.step_problem(&p, &step);
        let o = &problem.objective;
        let clamped = (-o.c.component_div(&o.h_diag)).zip_zip_map(
            &problem.bounds.lower,
            &problem.bounds.upper,
            |u, lo, hi| u.clamp(lo, hi),
        );
        if problem.is_feasible(&clamped, FEASIBILITY_TOL) {
            continue; // no solver runs for this one
        }
        with_rows_active += 1;
        let (ours, reference) = (solve_active_set(&problem).ok(), solve_clarabel(&problem));
        let reference = reference.filter(|u| problem.is_feasible(u, 1e-7));
        let (ours, reference) = match (ours, reference) {
            (Some(ours), Some(reference)) => (ours, reference),
            (None, None) => {
                infeasible += 1;
                continue;
            }
            (ours, reference) => {
                panic!("trial {trial}: active set {ours:?}, clarabel {reference:?}")
            }
        };
        assert!(
            problem.is_feasible(&ours, FEASIBILITY_TOL),
            "trial {trial}: infeasible"
        );
        // the optimum is unique (strictly convex): ours is no worse than clarabel's, which
        // stops at its own tolerance, and lies next to it
        let cost = |u: &JointVector| 0.5 * u.dot(&o.h_diag.component_mul(u)) + o.c.dot(u);
        assert!(
            cost(&ours) <= cost(&reference) + 1e-9,
            "trial {trial}: cost {} vs clarabel's {}",
            cost(&ours),
            cost(&reference)
        );
        assert!(
            (ours - reference).amax() < 1e-4,
            "trial {trial}: active set {ours} vs clarabel {reference}"
        );
        compared += 1;
    }
    assert!(
        with_rows_active >= 200,
        "only {with_rows_active} problems needed a solver"
    );
    assert_eq!(compared + infeasible, with_rows_active);
    assert!(
        compared >= 150,
        "{compared} compared, {infeasible} infeasible for both"
    );
    eprintln!("{compared} compared, {infeasible} infeasible for both, of {with_rows_active}");
}
