//! Arms of six and of four joints through the same library: the Kinova model with its last
//! joint, or its last three (the wrist), locked at 0 (merged into the end effector), built here
//! from the shipped files and committed as `tests/fixtures/kinova3-six/` and `kinova3-four/`
//! (staleness-tested, so the CLI's and the module's tests can load them). Their independent
//! answer is the seven-joint model with the locked joints at 0.

#![allow(clippy::unwrap_used)]

use ikinqp::Proposal;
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

/// Lock the joint the end effector hangs from at 0: the end-effector joint hangs from that
/// joint's parent at its origin, the locked link's capsules ride on the end effector, and the
/// SRDF's lines of the locked link go (its pairs are the end effector's now, disabled or
/// checked as those are). Returns the locked link's name.
fn lock_last_joint(robot: &mut urdf_rs::Robot, srdf: &mut String) -> String {
    let eef = robot
        .joints
        .iter()
        .position(|j| j.child.link == "eef")
        .expect("the end-effector joint");
    let locked = robot.joints[eef].parent.link.clone();
    let joint = robot
        .joints
        .iter()
        .position(|j| j.child.link == locked)
        .expect("the last joint");
    let parent_from_locked = isometry(&robot.joints[joint].origin);
    let locked_from_eef = isometry(&robot.joints[eef].origin);
    robot.joints[eef].parent.link = robot.joints[joint].parent.link.clone();
    robot.joints[eef].origin = pose(&(parent_from_locked * locked_from_eef));
    let link = robot
        .links
        .iter()
        .position(|l| l.name == locked)
        .expect("the locked link");
    let mut moved = robot.links.remove(link).collision;
    for c in &mut moved {
        c.origin = pose(&(locked_from_eef.inverse() * isometry(&c.origin)));
    }
    let eef_link = robot
        .links
        .iter_mut()
        .find(|l| l.name == "eef")
        .expect("eef");
    eef_link.collision.extend(moved);
    robot.joints.remove(joint);
    *srdf = srdf
        .lines()
        .filter(|l| !l.contains(&format!("\"{locked}\"")))
        .map(|l| format!("{l}\n"))
        .collect();
    locked
}

/// The Kinova's files with its last `7 - keep` joints locked at 0, named `kinova3_<name>`.
fn locked_files(keep: usize, name: &str) -> ModelFiles {
    let seven = ModelFiles::named("kinova3").expect("shipped");
    let mut robot = urdf_rs::read_from_string(&seven.urdf).expect("URDF");
    let mut srdf = seven.srdf.clone();
    for _ in keep..7 {
        lock_last_joint(&mut robot, &mut srdf);
    }
    robot.name = format!("kinova3_{name}");
    let urdf = urdf_rs::write_to_string(&robot).expect("write URDF");
    let mut scene: serde_json::Value = serde_json::from_str(&seven.scene).expect("scene");
    let keep_first = |v: &mut serde_json::Value| {
        v.as_array_mut().expect("joint list").truncate(keep);
    };
    keep_first(&mut scene["home_rad"]);
    for preset in ["left", "center", "right"] {
        keep_first(&mut scene["failsafe"]["presets_rad"][preset]);
    }
    scene["model"] = format!("kinova3_{name}").into();
    ModelFiles {
        urdf,
        srdf,
        scene: serde_json::to_string_pretty(&scene).expect("scene JSON") + "\n",
        cell: seven.cell,
    }
}

/// The Kinova with joint 7 locked (the bracelet merged into the end effector).
fn six_joint_files() -> ModelFiles {
    locked_files(6, "six")
}

/// The Kinova with joints 5 to 7 locked (the whole wrist merged into the end effector).
fn four_joint_files() -> ModelFiles {
    locked_files(4, "four")
}

fn fixture_dir(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("tests/fixtures/kinova3-{name}"))
}

/// The committed fixtures are what this file builds (`IKQ_BLESS=1` rewrites them).
#[test]
fn the_committed_fixtures_are_current() {
    for (name, files) in [("six", six_joint_files()), ("four", four_joint_files())] {
        let dir = fixture_dir(name);
        let cell = files.cell.clone().expect("the Kinova's cell");
        let wanted = [
            (format!("kinova3_{name}.urdf"), &files.urdf),
            (format!("kinova3_{name}.srdf"), &files.srdf),
            (format!("kinova3_{name}.scene.json"), &files.scene),
            (format!("kinova3_{name}.cell.json"), &cell),
        ];
        if std::env::var_os("IKQ_BLESS").is_some() {
            std::fs::create_dir_all(&dir).expect("fixture dir");
            for (file, text) in &wanted {
                std::fs::write(dir.join(file), text).expect("write fixture");
            }
        }
        for (file, text) in &wanted {
            let committed = std::fs::read_to_string(dir.join(file)).expect("committed fixture");
            assert_eq!(&committed, *text, "{file} is stale: run with IKQ_BLESS=1");
        }
    }
}

fn locked<const N: usize>(files: &ModelFiles) -> Corrector<N> {
    Corrector::new(RobotModel::<N>::from_files(files).expect("model")).expect("corrector")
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
    let four = AnyCorrector::from_files(&four_joint_files()).unwrap();
    assert!(matches!(four, AnyCorrector::Four(_)));
    assert_eq!(four.dof(), 4);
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

/// Every frame and every capsule of the arm of N joints is where the seven-joint arm puts it
/// with the locked joints at 0, and its Jacobians are its own finite differences.
fn is_seven_with_the_rest_at_zero<const N: usize>(
    c: &Corrector<N>,
    q: [f64; N],
) -> Result<(), TestCaseError> {
    let k = seven();
    let qn = JointVector::<N>::from(q);
    let q7 = JointVector::<7>::from_fn(|i, _| if i < N { q[i] } else { 0.0 });
    let (fnn, f7) = (forward(c.model(), &qn), forward(k.model(), &q7));
    for i in 0..=N {
        prop_assert!(
            (fnn[i].to_homogeneous() - f7[i].to_homogeneous()).amax() < 1e-9,
            "link {i}"
        );
    }
    let (eef_n, eef7) = (&fnn[c.model().eef_link()], &f7[k.model().eef_link()]);
    prop_assert!((eef_n.to_homogeneous() - eef7.to_homogeneous()).amax() < 1e-9);
    let (cn, c7) = (c.world_shapes(&fnn), k.world_shapes(&f7));
    prop_assert_eq!(cn.len(), c7.len());
    for s in &c7 {
        prop_assert!(
            cn.iter().any(|d| (d.a - s.a).norm() < 1e-9
                && (d.b - s.b).norm() < 1e-9
                && (d.radius - s.radius).abs() < 1e-12),
            "capsule {s:?}"
        );
    }
    let point = Point3::new(0.01, -0.02, 0.03);
    let eef = c.model().eef_link();
    let analytic = point_jacobian(c.model(), &fnn, eef, &(fnn[eef] * point));
    let numeric = point_jacobian_fd(c.model(), &qn, eef, &point, 1e-6);
    prop_assert!((analytic - numeric).amax() < 1e-6);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn six_joints_are_seven_with_the_last_at_zero(q in prop::array::uniform6(-2.5f64..2.5)) {
        is_seven_with_the_rest_at_zero(&locked::<6>(&six_joint_files()), q)?;
    }

    #[test]
    fn four_joints_are_seven_with_the_wrist_at_zero(q in prop::array::uniform4(-2.5f64..2.5)) {
        is_seven_with_the_rest_at_zero(&locked::<4>(&four_joint_files()), q)?;
    }
}

/// SAFE-1 for fewer joints: a wall in the path of the first joint's turn by `turn_rad` (its
/// centre at the height `wall_z(end effector's mid-path height)`) is avoided, every returned
/// point at least the buffer away by brute force over every pair.
fn avoids_a_wall_in_its_path<const N: usize>(
    c: &Corrector<N>,
    turn_rad: f64,
    wall_z: fn(f64) -> f64,
) {
    let q0 = c.model().home;
    let mut q1 = q0;
    q1[0] -= turn_rad;
    let params = Params {
        action_clip_rad: turn_rad,
        ..Params::default()
    };
    let request = |obstacles: Vec<WorldShape>| Request {
        q0,
        qd0: JointVector::<N>::zeros(),
        proposal: Proposal::Joints(q1),
        q_last_safe: None,
        obstacles: obstacles.into(),
        params: params.clone(),
    };
    // a wall across the middle of the end effector's unobstructed path
    let alone = c.correct(&request(vec![])).expect("solves");
    let eef_at = |q: &[f64]| {
        forward(c.model(), &JointVector::<N>::from_column_slice(q))[c.model().eef_link()]
            .translation
            .vector
    };
    let (start, end) = (
        eef_at(q0.as_slice()),
        eef_at(&alone.points.last().expect("points").q_rad),
    );
    let mid = (start + end) / 2.0;
    // thin along the path, upright, across it
    let yaw = (end.y - start.y).atan2(end.x - start.x) / 2.0;
    let wall = WorldShape::Box(BoxShape::new(
        "wall".into(),
        box_pose(
            [mid.x, mid.y, wall_z(mid.z)],
            [yaw.cos(), 0.0, 0.0, yaw.sin()],
        ),
        Vector3::new(0.01, 0.1, 0.15),
    ));
    let brute = |q: &[f64]| {
        let m = c.model();
        let shapes = c.world_shapes(&forward(m, &JointVector::<N>::from_column_slice(q)));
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
        assert_eq!(p.q_rad.len(), N);
        assert!(
            brute(&p.q_rad) >= 0.015,
            "SAFE-1 violated: {}",
            brute(&p.q_rad)
        );
    }
}

#[test]
fn a_six_joint_arm_avoids_a_wall_in_its_path() {
    avoids_a_wall_in_its_path(&locked::<6>(&six_joint_files()), 0.4, |_| 0.95);
}

#[test]
fn a_four_joint_arm_avoids_a_wall_in_its_path() {
    // its wrist straight up, the end effector is high (1.28 m) and wide: a longer turn, the
    // wall at the peg's height
    avoids_a_wall_in_its_path(&locked::<4>(&four_joint_files()), 0.8, |z| z - 0.1);
}

/// A three-joint arm whose URDF has a box, a cylinder and a sphere (no capsules), standing on a
/// floor: what a user's own arm with standard shapes looks like.
fn primitive_arm_files(last_geometry: &str) -> ModelFiles {
    let joint = |name: &str, parent: &str, child: &str, xyz: &str, axis: &str| {
        format!(
            r#"<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>
            <origin xyz="{xyz}" rpy="0 0 0"/><axis xyz="{axis}"/>
            <limit lower="-2.5" upper="2.5" effort="10" velocity="1.5"/></joint>"#
        )
    };
    let link = |name: &str, geometry: &str, xyz: &str| {
        format!(
            r#"<link name="{name}"><collision><origin xyz="{xyz}" rpy="0 0 0"/>
            <geometry>{geometry}</geometry></collision></link>"#
        )
    };
    let urdf = format!(
        r#"<robot name="primitives"><link name="world"/>
        <joint name="mount" type="fixed"><parent link="world"/><child link="base"/>
        <origin xyz="0 0 0.5" rpy="0 0 0"/></joint>
        {base}{j1}{l1}{j2}{l2}{j3}{l3}
        <joint name="tip" type="fixed"><parent link="l3"/><child link="eef"/>
        <origin xyz="0 0 0.3" rpy="0 0 0"/></joint><link name="eef"/></robot>"#,
        base = link("base", r#"<box size="0.2 0.2 0.1"/>"#, "0 0 0.05"),
        j1 = joint("j1", "base", "l1", "0 0 0.1", "0 0 1"),
        l1 = link("l1", r#"<box size="0.08 0.08 0.3"/>"#, "0 0 0.15"),
        j2 = joint("j2", "l1", "l2", "0 0 0.3", "0 1 0"),
        l2 = link(
            "l2",
            r#"<cylinder radius="0.04" length="0.3"/>"#,
            "0 0 0.15"
        ),
        j3 = joint("j3", "l2", "l3", "0 0 0.3", "0 1 0"),
        l3 = link("l3", last_geometry, "0 0 0.15"),
    );
    let srdf = r#"<robot name="primitives">
        <disable_collisions link1="base" link2="l1" reason="Adjacent"/>
        <disable_collisions link1="l1" link2="l2" reason="Adjacent"/>
        <disable_collisions link1="l2" link2="l3" reason="Adjacent"/></robot>"#;
    let q = |a: f64| format!("[{a}, 0.6, 0.9]");
    let scene = format!(
        r#"{{"home_rad": [0.0, 0.5, 0.8],
        "controller": {{"control_dt_s": 0.05, "kp": 50.0, "damping_ratio": 0.25,
          "setpoint_limit_rad": 0.05, "tracking_model": "pd", "tracking_margin_m": 0.003}},
        "failsafe": {{"presets_rad": {{"left": {}, "center": {}, "right": {}}},
          "table_center_y_m": 0.0, "table_width_m": 1.0}}}}"#,
        q(-0.9),
        q(0.0),
        q(0.9)
    );
    let cell = r#"{"about": "a floor", "environment": [{"id": "floor",
        "center_m": [0.0, 0.0, -0.05], "half_extents_m": [2.0, 2.0, 0.05],
        "quat_wxyz": [1.0, 0.0, 0.0, 0.0]}]}"#;
    ModelFiles {
        urdf,
        srdf: srdf.into(),
        scene,
        cell: Some(cell.into()),
    }
}

/// URDF boxes, cylinders and spheres are taken as the capsules that enclose them (every corner
/// of the box, every point on the cylinder's rims and the sphere's surface inside), the arm of
/// three joints they make corrects and is certified, and a mesh is refused naming its link.
#[test]
fn a_urdf_of_boxes_cylinders_and_spheres_is_enclosed_by_capsules() {
    let files = primitive_arm_files(r#"<sphere radius="0.05"/>"#);
    let any = AnyCorrector::from_files(&files).unwrap();
    assert!(matches!(any, AnyCorrector::Three(_)));
    let model = RobotModel::<3>::from_files(&files).unwrap();
    let at = |link: usize| {
        let s = model.shapes.iter().find(|s| s.link == link).unwrap();
        (s.capsule.a, s.capsule.b, s.capsule.radius)
    };
    let inside = |(a, b, r): (Point3<f64>, Point3<f64>, f64), p: Point3<f64>| {
        let d = b - a;
        let t = if d.norm() > 0.0 {
            ((p - a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (p - (a + d * t)).norm() <= r + 1e-12
    };
    // link 1: the box 0.08 x 0.08 x 0.3 centred 0.15 up its frame
    for corner in 0..8 {
        let s = |bit: usize, h: f64| if corner >> bit & 1 == 1 { h } else { -h };
        let p = Point3::new(s(0, 0.04), s(1, 0.04), 0.15 + s(2, 0.15));
        assert!(inside(at(1), p), "box corner {p:?} outside {:?}", at(1));
    }
    // link 2: the cylinder of radius 0.04, 0.3 long; link 3: the sphere of radius 0.05
    for k in 0..16 {
        let phi = k as f64 * std::f64::consts::TAU / 16.0;
        for z in [0.0, 0.3] {
            let p = Point3::new(0.04 * phi.cos(), 0.04 * phi.sin(), z);
            assert!(inside(at(2), p), "cylinder rim {p:?} outside {:?}", at(2));
        }
        let p = Point3::new(0.05 * phi.cos(), 0.0, 0.15 + 0.05 * phi.sin());
        assert!(inside(at(3), p), "sphere point {p:?} outside {:?}", at(3));
    }
    let c = Corrector::new(model).expect("its presets clear of the floor");
    avoids_a_wall_in_its_path(&c, 0.8, |z| z);
    let mesh = primitive_arm_files(r#"<mesh filename="wrist.stl"/>"#);
    let e = AnyCorrector::from_files(&mesh).unwrap_err().to_string();
    assert!(e.contains("link l3: mesh \"wrist.stl\""), "{e}");
}
