//! SAFE-6 (part): point Jacobians against central finite differences of the forward kinematics.

use ikinqp::kinematics::{
    drift_bound_m_per_rad, forward, frame_jacobian, point_jacobian, point_jacobian_fd,
};
use nalgebra::Point3;
use proptest::prelude::*;

/// The shipped arms have 7 joints.
type JointVector = ikinqp::JointVector<7>;
type RobotModel = ikinqp::RobotModel<7>;

fn model() -> RobotModel {
    RobotModel::shipped().expect("shipped model loads")
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]
    #[test]
    fn jacobian_equals_finite_differences(
        q in proptest::array::uniform7(-2.0f64..2.0),
        link in 0usize..9,
        p in proptest::array::uniform3(-0.1f64..0.1),
    ) {
        let model = model();
        let q = JointVector::from_column_slice(&q);
        let frames = forward(&model, &q);
        let p_link = Point3::new(p[0], p[1], p[2]);
        let p_world = frames[link] * p_link;
        let analytic = point_jacobian(&model, &frames, link, &p_world);
        let numeric = point_jacobian_fd(&model, &q, link, &p_link, 1e-6);
        for r in 0..3 {
            for c in 0..7 {
                prop_assert!((analytic[(r, c)] - numeric[(r, c)]).abs() < 1e-7,
                    "link {link} J[{r},{c}] analytic {} numeric {}", analytic[(r, c)], numeric[(r, c)]);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// The frame Jacobian of the task-space cost: its linear rows move the frame's origin as
    /// finite differences do, its angular rows turn the frame as finite differences do (the
    /// rotation vector of R(q + h e_j) R(q − h e_j)ᵀ over 2h).
    #[test]
    fn frame_jacobian_equals_finite_differences(
        q in proptest::array::uniform7(-2.0f64..2.0),
        link in 1usize..9,
    ) {
        let model = model();
        let q = JointVector::from_column_slice(&q);
        let jac = frame_jacobian(&model, &forward(&model, &q), link);
        let h = 1e-6;
        for j in 0..7 {
            let (mut qp, mut qm) = (q, q);
            qp[j] += h;
            qm[j] -= h;
            let (fp, fm) = (forward(&model, &qp)[link], forward(&model, &qm)[link]);
            let linear = (fp.translation.vector - fm.translation.vector) / (2.0 * h);
            let angular = (fp.rotation * fm.rotation.inverse()).scaled_axis() / (2.0 * h);
            for r in 0..3 {
                prop_assert!((jac[(r, j)] - linear[r]).abs() < 1e-7, "link {link} linear J[{r},{j}]");
                prop_assert!((jac[(r + 3, j)] - angular[r]).abs() < 1e-7, "link {link} angular J[{r},{j}]");
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    /// The tube's premise: no point of any collision shape moves farther than
    /// Σ_j bound_j |Δq_j| between two configurations (capsule end points, pushed out by the
    /// radius in every direction, are the shape's extreme points).
    #[test]
    fn shapes_move_no_farther_than_the_drift_bound(
        q in proptest::array::uniform7(-3.0f64..3.0),
        dq in proptest::array::uniform7(-0.3f64..0.3),
    ) {
        let model = model();
        let bound = drift_bound_m_per_rad(&model);
        let q = JointVector::from_column_slice(&q);
        let dq = JointVector::from_column_slice(&dq);
        let allowed = bound.dot(&dq.abs());
        let (before, after) = (forward(&model, &q), forward(&model, &(q + dq)));
        for s in &model.shapes {
            for p in [s.capsule.a, s.capsule.b] {
                let moved = (after[s.link] * p - before[s.link] * p).norm();
                prop_assert!(moved <= allowed + 1e-12, "link {} moved {moved} > {allowed}", s.link);
            }
        }
    }
}

#[test]
fn the_drift_bound_is_the_arm_s_reach_and_shrinks_along_the_chain() {
    let b = drift_bound_m_per_rad(&model());
    // Joint 1 turns the whole arm, gripper and peg: about a metre of lever, not 10 m or 10 cm.
    assert!(b[0] > 0.8 && b[0] < 2.0, "{b}");
    for j in 1..7 {
        assert!(b[j] <= b[j - 1] + 1e-12, "{b}");
    }
    assert!(b[6] > 0.1, "{b}"); // the last joint still swings the gripper and the peg
}

#[test]
fn chain_has_seven_joints_and_the_end_effector() {
    let m = model();
    assert_eq!(m.joints.len(), 7);
    assert_eq!(m.link_names.first().map(String::as_str), Some("base"));
    assert_eq!(m.link_names.last().map(String::as_str), Some("eef"));
    assert!(
        m.shapes.iter().any(|s| s.link == m.eef_link()),
        "gripper and peg have shapes"
    );
    assert!(!m.self_pairs.is_empty());
    assert!(m.environment.iter().any(|b| b.id() == "table"));
}

/// Every shipped model names its held tool (the peg); without it the model keeps every other
/// shape and every self pair between them, and the end effector's clearance from the table
/// only grows (the peg is what reaches furthest down).
#[test]
fn a_model_without_its_tool_keeps_the_rest() {
    use ikinqp::AnyCorrector;
    for name in ikinqp::model::shipped_names() {
        if AnyCorrector::load(name).expect("loads").dof() != 7 {
            continue;
        }
        let with = RobotModel::named(name).expect("loads");
        assert!(with.has_tool(), "{name}: no collision named \"tool\"");
        let without = with.clone().without_tool();
        assert!(!without.has_tool());
        let tools = with.shapes.iter().filter(|s| s.tool).count();
        assert_eq!(tools, 1, "{name}");
        assert_eq!(without.shapes.len(), with.shapes.len() - tools);
        let kept = with
            .self_pairs
            .iter()
            .filter(|&&(i, j)| !with.shapes[i].tool && !with.shapes[j].tool);
        assert_eq!(without.self_pairs.len(), kept.count(), "{name}");
        for &(i, j) in &without.self_pairs {
            assert!(i < without.shapes.len() && j < without.shapes.len());
        }
        let (a, b) = (
            ikinqp::Corrector::new(with).expect("presets safe"),
            ikinqp::Corrector::new(without).expect("presets safe"),
        );
        let q = a.model().home;
        let (da, db) = (a.clearance(&q, &[], 1.0), b.clearance(&q, &[], 1.0));
        assert!(
            db.min_distance_m >= da.min_distance_m,
            "{name}: {da:?} {db:?}"
        );
    }
}
