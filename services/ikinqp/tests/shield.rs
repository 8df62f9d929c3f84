//! The shield (issue 18's comparison): its reachable-set check against brute force. The arm's
//! motion is integrated independently (RK4 of the decoupled PD law at 0.5 ms, set-points held
//! per step), every moving obstacle is grown by its speed bound times the time (exactly where
//! it can be), and every 2.5 ms of a plan the shield accepted the arm is checked pair by pair.

mod common;
use common::*;

use ikinqp::geometry::{BoxShape, Capsule, WorldShape};
use ikinqp::kinematics::forward;
use ikinqp::model::box_pose;
use ikinqp::qp::limits::controller_reach::ControllerReach;
use ikinqp::{Corrector, Params, ShieldAction, ShieldRequest};
use nalgebra::{Point3, Vector3};
use proptest::prelude::*;
use std::sync::Arc;

const SUBSTEP_S: f64 = 0.0005;
const CHECK_EVERY: usize = 5; // substeps: every 2.5 ms

fn params(speed_m_s: f64) -> Params {
    Params {
        obstacle_speed_m_s: speed_m_s,
        ..corrector().default_params()
    }
}

fn request(
    q0: JointVector,
    qd0: JointVector,
    lead: JointVector,
    obstacles: Vec<WorldShape>,
    p: Params,
) -> ShieldRequest {
    ShieldRequest {
        q0,
        qd0,
        setpoint: q0 + lead,
        obstacles: Arc::from(obstacles),
        params: p,
    }
}

/// A forearm-sized capsule from `a` to `b`, moving (its velocity's value is not used).
fn forearm(a: [f64; 3], b: [f64; 3]) -> WorldShape {
    WorldShape::Capsule {
        id: "forearm".into(),
        capsule: Capsule {
            a: Point3::from(a),
            b: Point3::from(b),
            radius: 0.04,
        },
        velocity_m_s: Some([Vector3::zeros(), Vector3::zeros()]),
        bounds: Default::default(),
    }
}

/// One RK4 substep of q̈ = kp (s − q) − kd q̇, every joint alike.
fn rk4(q: &mut JointVector, qd: &mut JointVector, s: &JointVector, kp: f64, kd: f64) {
    let acc = |q: &JointVector, v: &JointVector| (s - q) * kp - v * kd;
    let h = SUBSTEP_S;
    let (k1q, k1v) = (*qd, acc(q, qd));
    let (q2, v2) = (*q + k1q * (h / 2.0), *qd + k1v * (h / 2.0));
    let (k2q, k2v) = (v2, acc(&q2, &v2));
    let (q3, v3) = (*q + k2q * (h / 2.0), *qd + k2v * (h / 2.0));
    let (k3q, k3v) = (v3, acc(&q3, &v3));
    let (q4, v4) = (*q + k3q * h, *qd + k3v * h);
    let (k4q, k4v) = (v4, acc(&q4, &v4));
    *q += (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (h / 6.0);
    *qd += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
}

/// The lowest clearance (brute force) of the plan `first` step then braking, while the arm
/// moves, against every moving obstacle grown by speed · t, plus 0.5 s at rest against what
/// does not move. Returns (while moving, at rest).
fn brute_force_plan(c: &Corrector, req: &ShieldRequest, first: Option<JointVector>) -> (f64, f64) {
    let p = &req.params;
    let kd = 2.0 * p.controller_kp.sqrt() * p.controller_damping_ratio;
    let step = ControllerReach::new(
        p.controller_kp,
        p.controller_damping_ratio,
        p.setpoint_limit_rad,
        p.dt_s,
    )
    .expect("model");
    let substeps = (p.dt_s / SUBSTEP_S).round() as usize;
    let (mut q, mut qd) = (req.q0, req.qd0);
    let fixed = ikinqp::geometry::fixed_shapes(&req.obstacles);
    let mut moving_min = f64::INFINITY;
    let mut t = 0.0;
    let mut k = 0;
    while k == 0 && first.is_some() || qd.amax() > 1e-3 {
        let lead = match (k, first) {
            (0, Some(d)) => d,
            _ => qd
                .map(|v| (-step.e * v / step.f).clamp(-p.setpoint_limit_rad, p.setpoint_limit_rad)),
        };
        let s = q + lead;
        for i in 1..=substeps {
            rk4(&mut q, &mut qd, &s, p.controller_kp, kd);
            t += SUBSTEP_S;
            if i % CHECK_EVERY == 0 {
                let world: Vec<WorldShape> = req
                    .obstacles
                    .iter()
                    .map(|o| o.reachable(p.obstacle_speed_m_s * t))
                    .collect();
                moving_min = moving_min.min(brute_force_min_distance(c, &q, &world));
            }
        }
        k += 1;
        assert!(
            k <= ikinqp::shield::MAX_BRAKE_STEPS,
            "the plan did not stop"
        );
    }
    let mut rest_min = f64::INFINITY;
    let s = q;
    for i in 1..=(0.5 / SUBSTEP_S) as usize {
        rk4(&mut q, &mut qd, &s, p.controller_kp, kd);
        if i % CHECK_EVERY == 0 {
            rest_min = rest_min.min(brute_force_min_distance(c, &q, &fixed));
        }
    }
    (moving_min, rest_min)
}

fn arb_obstacle() -> impl Strategy<Value = WorldShape> {
    (
        proptest::array::uniform3(0.0f64..1.0),
        proptest::array::uniform3(0.02f64..0.1),
        proptest::bool::ANY,
        proptest::bool::ANY,
    )
        .prop_map(|(u, h, capsule, moves)| {
            let c = Vector3::new(-0.45 + 0.5 * u[0], -0.45 + 0.9 * u[1], 0.85 + 0.3 * u[2]);
            let v = moves.then(Vector3::zeros);
            if capsule {
                let d = Vector3::from(h);
                WorldShape::Capsule {
                    id: "arm".into(),
                    capsule: Capsule {
                        a: Point3::from(c - d),
                        b: Point3::from(c + d),
                        radius: 0.03 + h[1] / 4.0,
                    },
                    velocity_m_s: v.map(|v| [v, v]),
                    bounds: Default::default(),
                }
            } else {
                let b = BoxShape::new(
                    "cart".into(),
                    box_pose(c.into(), [1.0, 0.0, 0.0, 0.0]),
                    h.into(),
                );
                WorldShape::Box(match v {
                    Some(v) => b.moving(v),
                    None => b,
                })
            }
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Whatever the shield lets run (the policy's step, or a brake it calls verified) keeps
    /// buffer + tracking margin from every place the obstacles can be while the arm moves,
    /// and from what does not move once it rests.
    #[test]
    fn what_the_shield_verifies_keeps_clear_by_brute_force(
        dq in proptest::array::uniform7(-0.15f64..0.15),
        qd in proptest::array::uniform7(-0.4f64..0.4),
        lead in proptest::array::uniform7(-1.0f64..1.0),
        obstacles in proptest::collection::vec(arb_obstacle(), 1..=2),
        speed in 0.0f64..1.0,
    ) {
        let c = corrector();
        let p = params(speed);
        let required = p.buffer_m + p.tracking_margin_m;
        let lead = JointVector::from(lead) * p.setpoint_limit_rad;
        let req = request(home() + JointVector::from(dq), qd.into(), lead, obstacles, p);
        let d = c.shield(&req).expect("decision");
        prop_assert!(d.setpoint_rad.iter().zip(req.q0.iter()).all(|(s, q)| (s - q).abs() <= req.params.setpoint_limit_rad + 1e-12));
        if d.verified {
            let first = (d.action == ShieldAction::Intended).then_some(lead);
            let (moving, rest) = brute_force_plan(&c, &req, first);
            prop_assert!(moving >= required - 1e-9, "moving: {moving} < {required} ({d:?})");
            prop_assert!(rest >= required - 1e-9, "at rest: {rest} < {required} ({d:?})");
            prop_assert!(d.clearance_bound_m <= moving.min(rest) + 1e-9, "the bound is a lower bound");
        } else {
            prop_assert_eq!(d.action, ShieldAction::Brake);
        }
    }
}

/// A forearm 20 cm beside the gripper: standing still it does not stop the policy; allowed to
/// move at 2 m/s it could reach the arm before the arm stops, so the arm brakes. At rest the
/// brake is verified (an obstacle walking into an arm at rest is not the arm's doing).
#[test]
fn a_person_who_can_reach_the_moving_arm_makes_it_brake() {
    let c = corrector();
    let q = home();
    let m = c.model();
    let eef = forward(m, &q)[m.eef_link()].translation.vector;
    let a = [eef.x - 0.1, eef.y + 0.2, eef.z];
    let b = [eef.x + 0.1, eef.y + 0.2, eef.z];
    let mut lead = JointVector::zeros();
    lead[0] = 0.01; // turning about the base
    let moving = |speed: f64, qd: JointVector| {
        c.shield(&request(q, qd, lead, vec![forearm(a, b)], params(speed)))
            .expect("decision")
    };
    let still = moving(0.0, JointVector::zeros());
    assert_eq!(still.action, ShieldAction::Intended, "{still:?}");
    let fast = moving(2.0, JointVector::zeros());
    assert_eq!(fast.action, ShieldAction::Brake, "{fast:?}");
    assert!(fast.verified, "at rest, braking is verified: {fast:?}");
    assert_eq!(fast.stop_time_s, 0.0);
    let rolling = moving(2.0, JointVector::repeat(0.5));
    assert_eq!(rolling.action, ShieldAction::Brake);
    assert!(
        !rolling.verified,
        "a moving arm cannot be shown to stop in time: {rolling:?}"
    );
    // the same capsule without a velocity is fixed: its speed bound does not apply
    let mut fixed = forearm(a, b);
    if let WorldShape::Capsule { velocity_m_s, .. } = &mut fixed {
        *velocity_m_s = None;
    }
    let d = c
        .shield(&request(
            q,
            JointVector::zeros(),
            lead,
            vec![fixed],
            params(2.0),
        ))
        .expect("decision");
    assert_eq!(d.action, ShieldAction::Intended, "{d:?}");
}

#[test]
fn bad_requests_name_their_field() {
    let c = corrector();
    let q = home();
    let err = |req: ShieldRequest| c.shield(&req).expect_err("refused").to_string();
    let too_far = request(
        q,
        JointVector::zeros(),
        JointVector::repeat(0.2),
        vec![],
        params(1.0),
    );
    assert!(err(too_far).contains("setpoint_rad[0]"));
    let mut nan = JointVector::zeros();
    nan[3] = f64::NAN;
    let bad = request(q, nan, JointVector::zeros(), vec![], params(1.0));
    assert!(err(bad).contains("qd0_rad_s[3]"));
    // a start no arm has: far outside its joints' range, or spinning at 1e300 rad/s
    let far = request(
        q * 1e6,
        JointVector::zeros(),
        JointVector::zeros(),
        vec![],
        params(1.0),
    );
    assert!(err(far).contains("q0_rad[0]"));
    let spinning = request(
        q,
        JointVector::repeat(1e300),
        JointVector::zeros(),
        vec![],
        params(1.0),
    );
    assert!(err(spinning).contains("qd0_rad_s[0]"));
    let velocity_model = Params {
        tracking_model: ikinqp::params::TrackingModel::Velocity,
        ..params(1.0)
    };
    let bad = request(
        q,
        JointVector::zeros(),
        JointVector::zeros(),
        vec![],
        velocity_model,
    );
    assert!(err(bad).contains("params.tracking_model"));
    let fast = Params {
        obstacle_speed_m_s: 11.0,
        ..params(1.0)
    };
    let bad = request(q, JointVector::zeros(), JointVector::zeros(), vec![], fast);
    assert!(err(bad).contains("obstacle_speed_m_s"));
}
