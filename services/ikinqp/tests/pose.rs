//! Task-space proposals (docs/corrector.md): the end effector's pose reached by the inverse
//! kinematics inside the QP, every point certified as a joint target's are.

use ikinqp::kinematics::forward;
use ikinqp::params::TrackingModel;
use ikinqp::pose::{Frame, Pose, PoseProposal, Proposal};
use ikinqp::{Corrector, Error, Request, Status};
use nalgebra::{UnitQuaternion, Vector3};
use proptest::prelude::*;

mod common;
use common::*;

fn pose_request(c: &Corrector, q0: JointVector, target: PoseProposal) -> Request {
    Request {
        q0,
        qd0: JointVector::zeros(),
        proposal: Proposal::Pose(target),
        q_last_safe: None,
        obstacles: Vec::new().into(),
        params: c.default_params(),
    }
}

fn eef_pose(c: &Corrector, q: &[f64]) -> Pose {
    let frames = forward(c.model(), &JointVector::from_column_slice(q));
    Pose::of(&frames[c.model().eef_link()])
}

/// Every point keeps the buffer (brute force, not the corrector's own pruning) and the joint
/// ranges.
fn assert_certified(
    c: &Corrector,
    reply: &ikinqp::Correction,
    obstacles: &[ikinqp::geometry::WorldShape],
) {
    let (lo, hi) = (c.model().lower_rad(), c.model().upper_rad());
    for p in &reply.points[1..] {
        let q = JointVector::from_column_slice(&p.q_rad);
        let d = brute_force_min_distance(c, &q, obstacles);
        assert!(d >= 0.015 - 1e-9, "a point {d} m from the world");
        assert!(
            (0..7).all(|i| q[i] >= lo[i] && q[i] <= hi[i]),
            "a point outside the joint ranges"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    /// A target a few centimetres and a tenth of a radian from the start, given as a change in
    /// any frame, is reached: in one correction where the arm follows its points (the velocity
    /// model), in a few chained ones under the Kinova's own controller (pd: 0.5 s is less than
    /// its settling time, so the first ends short and says so). Reached means the last point's
    /// exact forward kinematics is within the tolerances (1 mm, 0.01 rad); every point of every
    /// correction is certified.
    #[test]
    fn a_reachable_pose_is_reached_and_certified(
        dp in proptest::array::uniform3(-0.05f64..0.05),
        dr in proptest::array::uniform3(-0.1f64..0.1),
        frame in 0usize..3,
        pd in proptest::bool::ANY,
    ) {
        let c = corrector();
        let frame = [Frame::World, Frame::Base, Frame::Eef][frame];
        let q0 = home();
        let goal = PoseProposal::new(frame, true, &dp, &dr)
            .expect("valid")
            .resolve(c.model(), &forward(c.model(), &q0));
        // chained, each correction from the last one's end: the goal as a world pose
        let target = PoseProposal::new(
            Frame::World,
            false,
            goal.position_m.as_slice(),
            goal.rotation.scaled_axis().as_slice(),
        )
        .expect("valid");
        let (mut q, mut qd) = (q0, JointVector::zeros());
        let mut calls = 0;
        let reached = loop {
            let mut req = pose_request(&c, q, target);
            req.qd0 = qd;
            if !pd {
                req.params.tracking_model = TrackingModel::Velocity;
            }
            let reply = c.correct(&req).expect("solves");
            prop_assert_eq!(reply.status, Status::Ok);
            assert_certified(&c, &reply, &[]);
            calls += 1;
            let last = reply.points.last().expect("points");
            (q, qd) = (JointVector::from_column_slice(&last.q_rad), JointVector::from_column_slice(&last.qd_rad_s));
            let residual = reply.pose_error.expect("a pose proposal has a residual");
            if residual.reached || calls == 4 {
                break residual.reached;
            }
        };
        prop_assert!(reached, "not reached in {calls} ({frame:?} {dp:?} {dr:?}, pd {pd})");
        prop_assert!(pd || calls == 1, "the velocity model took {calls} corrections");
        // independently: the goal the request names, against the last point's exact pose
        let e = goal.error_from(&eef_pose(&c, q.as_slice()));
        prop_assert!(e.fixed_rows::<3>(0).norm() <= 1e-3 && e.fixed_rows::<3>(3).norm() <= 0.01);
    }
}

/// The same pose in the world frame, as a world-frame change, and in the base frame: one
/// reply.
#[test]
fn one_pose_in_three_frames_is_one_correction() {
    let c = corrector();
    let q0 = home();
    let start = eef_pose(&c, q0.as_slice());
    let turn = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.05, -0.08));
    let (p, r) = (
        start.position_m + Vector3::new(0.03, -0.02, 0.01),
        turn * start.rotation,
    );
    let world = PoseProposal::new(
        Frame::World,
        false,
        p.as_slice(),
        r.scaled_axis().as_slice(),
    );
    let delta = PoseProposal::new(
        Frame::World,
        true,
        &[0.03, -0.02, 0.01],
        &[0.0, 0.05, -0.08],
    );
    let base = c.model().world_from_base.inverse() * nalgebra::Isometry3::from_parts(p.into(), r);
    let in_base = PoseProposal::new(
        Frame::Base,
        false,
        base.translation.vector.as_slice(),
        base.rotation.scaled_axis().as_slice(),
    );
    let replies: Vec<_> = [world, delta, in_base]
        .into_iter()
        .map(|t| {
            c.correct(&pose_request(&c, q0, t.expect("valid")))
                .expect("solves")
        })
        .collect();
    for r in &replies[1..] {
        for (a, b) in r.points.iter().zip(&replies[0].points) {
            for (x, y) in a.q_rad.iter().zip(b.q_rad.iter()) {
                assert!((x - y).abs() < 1e-9, "the frames disagree: {x} vs {y}");
            }
        }
    }
}

/// A target out of reach (3 m away) gets the certified motion toward it, and the reply says
/// it was not reached and by how much.
#[test]
fn an_unreachable_pose_gets_the_nearest_certified_motion_and_says_so() {
    let c = corrector();
    let q0 = home();
    let target = PoseProposal::new(Frame::World, true, &[3.0, 0.0, 0.0], &[0.0; 3]).expect("valid");
    let reply = c.correct(&pose_request(&c, q0, target)).expect("solves");
    assert_certified(&c, &reply, &[]);
    let residual = reply.pose_error.expect("residual");
    assert!(
        !residual.reached && residual.position_m > 2.0,
        "{residual:?}"
    );
    let (first, last) = (
        eef_pose(&c, q0.as_slice()),
        eef_pose(&c, &reply.points.last().expect("points").q_rad),
    );
    assert!(
        last.position_m.x > first.position_m.x + 0.01,
        "the arm heads for it"
    );
}

/// A box between the end effector and its target: the motion keeps the buffer from it, and the
/// target is not reached.
#[test]
fn a_box_in_the_way_stops_the_motion_at_the_buffer() {
    let c = corrector();
    let q0 = home();
    let start = eef_pose(&c, q0.as_slice()).position_m;
    let wall = obstacle(
        "wall",
        [start.x, start.y - 0.15, start.z],
        [0.15, 0.02, 0.15],
    );
    let target =
        PoseProposal::new(Frame::World, true, &[0.0, -0.25, 0.0], &[0.0; 3]).expect("valid");
    let mut req = pose_request(&c, q0, target);
    req.obstacles = vec![wall.clone()].into();
    let d0 = brute_force_min_distance(&c, &q0, std::slice::from_ref(&wall));
    assert!(d0 > 0.015, "the start is clear ({d0} m)");
    let reply = c.correct(&req).expect("solves");
    assert_certified(&c, &reply, std::slice::from_ref(&wall));
    assert!(!reply.pose_error.expect("residual").reached);
    assert!(reply.corrected_steps > 0, "the box shaped the motion");
}

/// A pose proposal leaves the arm's null space to the damping terms: with both at 0 it is
/// refused naming the field; a request with q1 and a pose, or neither, is refused naming q1.
#[test]
fn a_pose_proposal_without_damping_or_with_q1_is_refused() {
    let c = corrector();
    let target = PoseProposal::new(Frame::Eef, true, &[0.0; 3], &[0.0; 3]).expect("valid");
    let mut req = pose_request(&c, home(), target);
    req.params.w_velocity = 0.0;
    req.params.w_smooth = 0.0;
    assert!(
        matches!(c.correct(&req), Err(Error::Invalid { field, .. }) if field == "params.w_velocity")
    );
    let t = ikinqp::pose::EefTarget {
        position_m: vec![0.0; 3],
        rotation_rad: vec![0.0; 3],
        ..Default::default()
    };
    for (q1, target) in [(&[0.0; 7][..], Some(&t)), (&[][..], None)] {
        let e = ikinqp::pose::proposal_of::<7>(q1, target).expect_err("refused");
        assert!(matches!(e, Error::Invalid { field, .. } if field == "q1_rad"));
    }
}
