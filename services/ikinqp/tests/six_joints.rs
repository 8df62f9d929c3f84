//! An arm of six joints through the same library: the Kinova model with its last joint locked
//! at 0 (the bracelet merged into the end effector), built here from the shipped files and
//! committed as `tests/fixtures/kinova3-six/` (staleness-tested, so the CLI's tests can load
//! it). Its independent answer is the seven-joint model at q7 = 0.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use ikinqp::geometry::{self, BoxShape, WorldShape};
use ikinqp::kinematics::{forward, point_jacobian, point_jacobian_fd};
use ikinqp::model::{ModelFiles, RobotModel, box_pose};
use ikinqp::{AnyCorrector, Corrector, JointVector, Params, Request};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;

fn isometry(p: &urdf_rs::Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]),
        UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]),
    )
}

fn pose(t: &Isometry3<f64>) -> urdf_rs::Pose {
    let (r, p, y) = t.rotation.euler_angles();
    let v = t.translation.vector;
    urdf_rs::Pose {
        xyz: urdf_rs::Vec3([v.x, v.y, v.z]),
        rpy: urdf_rs::Vec3([r, p, y]),
    }
}

/// The Kinova's files with joint 7 locked at 0: the end-effector joint hangs from wrist_2 at
/// joint 7's origin, and the bracelet's capsules ride on the end effector.
fn six_joint_files() -> ModelFiles {
    let seven = ModelFiles::named("kinova3").expect("shipped");
    let mut robot = urdf_rs::read_from_string(&seven.urdf).expect("URDF");
    let j7 = robot
        .joints
        .iter()
        .position(|j| j.child.link == "bracelet")
        .expect("joint 7");
    let eef = robot
        .joints
        .iter()
        .position(|j| j.parent.link == "bracelet")
        .expect("the end-effector joint");
    let wrist_from_bracelet = isometry(&robot.joints[j7].origin);
    let bracelet_from_eef = isometry(&robot.joints[eef].origin);
    robot.joints[eef].parent.link = robot.joints[j7].parent.link.clone();
    robot.joints[eef].origin = pose(&(wrist_from_bracelet * bracelet_from_eef));
    let bracelet = robot
        .links
        .iter()
        .position(|l| l.name == "bracelet")
        .expect("bracelet");
    let mut moved = robot.links.remove(bracelet).collision;
    for c in &mut moved {
        c.origin = pose(&(bracelet_from_eef.inverse() * isometry(&c.origin)));
    }
    let eef_link = robot
        .links
        .iter_mut()
        .find(|l| l.name == "eef")
        .expect("eef");
    eef_link.collision.extend(moved);
    robot.joints.remove(j7);
    robot.name = "kinova3_six".into();
    let urdf = urdf_rs::write_to_string(&robot).expect("write URDF");
    // the bracelet's pairs are the end effector's now (disabled or checked as those are)
    let srdf: String = seven
        .srdf
        .lines()
        .filter(|l| !l.contains("\"bracelet\""))
        .map(|l| format!("{l}\n"))
        .collect();
    let mut scene: serde_json::Value = serde_json::from_str(&seven.scene).expect("scene");
    let six = |v: &mut serde_json::Value| {
        v.as_array_mut().expect("joint list").truncate(6);
    };
    six(&mut scene["home_rad"]);
    for preset in ["left", "center", "right"] {
        six(&mut scene["failsafe"]["presets_rad"][preset]);
    }
    scene["model"] = "kinova3_six".into();
    ModelFiles {
        urdf,
        srdf,
        scene: serde_json::to_string_pretty(&scene).expect("scene JSON") + "\n",
    }
}

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/kinova3-six")
}

/// The committed fixture is what this file builds (`IKQ_BLESS=1` rewrites it).
#[test]
fn the_committed_six_joint_fixture_is_current() {
    let files = six_joint_files();
    let dir = fixture_dir();
    let wanted = [
        ("kinova3_six.urdf", &files.urdf),
        ("kinova3_six.srdf", &files.srdf),
        ("kinova3_six.scene.json", &files.scene),
    ];
    if std::env::var_os("IKQ_BLESS").is_some() {
        std::fs::create_dir_all(&dir).expect("fixture dir");
        for (name, text) in wanted {
            std::fs::write(dir.join(name), text).expect("write fixture");
        }
    }
    for (name, text) in wanted {
        let committed = std::fs::read_to_string(dir.join(name)).expect("committed fixture");
        assert_eq!(&committed, text, "{name} is stale: run with IKQ_BLESS=1");
    }
}

fn six() -> Corrector<6> {
    Corrector::new(RobotModel::<6>::from_files(&six_joint_files()).expect("six")).expect("ok")
}

fn seven() -> Corrector<7> {
    Corrector::new(RobotModel::<7>::named("kinova3").expect("seven")).expect("ok")
}

#[test]
fn the_joint_count_is_the_urdf_s() {
    let files = six_joint_files();
    assert_eq!(files.joint_count().unwrap(), 6);
    let any = AnyCorrector::from_files(&files).unwrap();
    assert!(matches!(any, AnyCorrector::Six(_)));
    assert_eq!(any.dof(), 6);
    let e = RobotModel::<7>::from_files(&files).unwrap_err().to_string();
    assert!(e.contains("has 6 joints"), "{e}");
    assert_eq!(AnyCorrector::shipped().unwrap().dof(), 7);
}

#[test]
fn a_collision_shape_off_the_chain_is_refused() {
    let mut files = six_joint_files();
    files.urdf = files.urdf.replace(
        "</robot>",
        "<link name=\"loose\"><collision><geometry><capsule radius=\"0.1\" length=\"0.2\"/></geometry></collision></link></robot>",
    );
    let e = AnyCorrector::from_files(&files).unwrap_err().to_string();
    assert!(e.contains("link loose has collision shapes"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Every frame and every capsule of the six-joint arm is where the seven-joint arm puts it
    /// at q7 = 0, and its Jacobians are its own finite differences.
    #[test]
    fn six_joints_are_seven_with_the_last_at_zero(q in prop::array::uniform6(-2.5f64..2.5)) {
        let (s, k) = (six(), seven());
        let q6 = JointVector::<6>::from(q);
        let q7 = JointVector::<7>::from_fn(|i, _| if i < 6 { q[i] } else { 0.0 });
        let (f6, f7) = (forward(s.model(), &q6), forward(k.model(), &q7));
        for i in 0..7 {
            prop_assert!((f6[i].to_homogeneous() - f7[i].to_homogeneous()).amax() < 1e-9, "link {i}");
        }
        let (eef6, eef7) = (&f6[s.model().eef_link()], &f7[k.model().eef_link()]);
        prop_assert!((eef6.to_homogeneous() - eef7.to_homogeneous()).amax() < 1e-9);
        let (c6, c7) = (s.world_shapes(&f6), k.world_shapes(&f7));
        prop_assert_eq!(c6.len(), c7.len());
        for c in &c7 {
            prop_assert!(c6.iter().any(|d| (d.a - c.a).norm() < 1e-9 && (d.b - c.b).norm() < 1e-9
                && (d.radius - c.radius).abs() < 1e-12), "capsule {c:?}");
        }
        let point = Point3::new(0.01, -0.02, 0.03);
        let eef = s.model().eef_link();
        let analytic = point_jacobian(s.model(), &f6, eef, &(f6[eef] * point));
        let numeric = point_jacobian_fd(s.model(), &q6, eef, &point, 1e-6);
        prop_assert!((analytic - numeric).amax() < 1e-6);
    }
}

/// SAFE-1 for six joints: a wall in the path is avoided, every returned point at least the
/// buffer away by brute force over every pair.
#[test]
fn a_six_joint_arm_avoids_a_wall_in_its_path() {
    let c = six();
    let q0 = c.model().home;
    let mut q1 = q0;
    q1[0] -= 0.4;
    let params = Params {
        action_clip_rad: 0.4,
        ..Params::default()
    };
    let request = |obstacles: Vec<WorldShape>| Request {
        q0,
        qd0: JointVector::<6>::zeros(),
        q1,
        q_last_safe: None,
        obstacles: obstacles.into(),
        params: params.clone(),
    };
    // a wall across the middle of the end effector's unobstructed path
    let alone = c.correct(&request(vec![])).expect("solves");
    let eef_at = |q: &[f64]| {
        forward(c.model(), &JointVector::<6>::from_column_slice(q))[c.model().eef_link()]
            .translation
            .vector
    };
    let (start, end) = (
        eef_at(q0.as_slice()),
        eef_at(&alone.points.last().expect("points").q_rad),
    );
    let mid = (start + end) / 2.0;
    let wall = WorldShape::Box(BoxShape::new(
        "wall".into(),
        box_pose([mid.x, mid.y, 0.95], [1.0, 0.0, 0.0, 0.0]),
        Vector3::new(0.1, 0.01, 0.15),
    ));
    let brute = |q: &[f64]| {
        let m = c.model();
        let shapes = c.world_shapes(&forward(m, &JointVector::<6>::from_column_slice(q)));
        let mut best = f64::INFINITY;
        for (i, _) in m.shapes.iter().enumerate().filter(|(_, s)| s.link > 0) {
            for w in m.environment.iter().chain(std::iter::once(&wall)) {
                if let WorldShape::Box(b) = w
                    && let Some(p) = geometry::capsule_box(&shapes[i], b, 10.0)
                {
                    best = best.min(p.distance_m);
                }
            }
        }
        for &(i, j) in &m.self_pairs {
            if let Some(p) = geometry::capsule_capsule(&shapes[i], &shapes[j], 10.0) {
                best = best.min(p.distance_m);
            }
        }
        best
    };
    assert!(brute(q0.as_slice()) > 0.015, "the start must be clear");
    assert!(
        alone.points.iter().any(|p| brute(&p.q_rad) < 0.015),
        "the wall must be in the path"
    );
    let out = c.correct(&request(vec![wall.clone()])).expect("solves");
    assert!(out.corrected_steps > 0);
    for p in &out.points {
        assert_eq!(p.q_rad.len(), 6);
        assert!(
            brute(&p.q_rad) >= 0.015,
            "SAFE-1 violated: {}",
            brute(&p.q_rad)
        );
    }
}
