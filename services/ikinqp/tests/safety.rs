//! Safety properties of the corrector, tied to the requirements in docs/safety.md.

use ikinqp::Proposal;
use ikinqp::clearance::Clearance;
use ikinqp::correct::Step;
use ikinqp::geometry::{BoxShape, Capsule, WorldShape};
use ikinqp::kinematics::forward;
use ikinqp::params::TrackingModel;
use ikinqp::qp::limits::controller_reach::ControllerReach;
use ikinqp::{Corrector, Error, Params, Request, Status, Target};
use nalgebra::Vector3;
use proptest::prelude::*;

mod common;
use common::*;

/// The same shape under another id.
fn renamed(shape: WorldShape, id: String) -> WorldShape {
    match shape {
        WorldShape::Box(b) => {
            WorldShape::Box(BoxShape::new(id, b.world_from_box, b.half_extents_m))
        }
        WorldShape::Capsule {
            capsule,
            velocity_m_s,
            ..
        } => WorldShape::Capsule {
            id,
            capsule,
            velocity_m_s,
            bounds: Default::default(),
        },
    }
}

fn request(
    q0: JointVector,
    qd0: JointVector,
    q1: JointVector,
    obstacles: Vec<WorldShape>,
) -> Request {
    Request {
        q0,
        qd0,
        proposal: Proposal::Joints(q1),
        q_last_safe: None,
        obstacles: obstacles.into(),
        params: Params::default(),
    }
}

/// A box, or a capsule the size of a forearm or a hand, somewhere over the table, possibly in
/// the arm's path.
fn arb_obstacle() -> impl Strategy<Value = WorldShape> {
    (
        proptest::array::uniform3(0.0f64..1.0),
        proptest::array::uniform3(0.02f64..0.12),
        proptest::option::of(proptest::array::uniform3(-1.0f64..1.0)),
    )
        .prop_map(|(u, h, axis)| {
            let c = [
                -0.45 + 0.5 * u[0],
                -0.45 + 0.9 * u[1],
                0.8 + h[2] + 0.3 * u[2],
            ];
            match axis {
                None => obstacle("box", c, h),
                Some(axis) => {
                    // half length 2-12 cm along a random direction, radius 2-6 cm
                    let d = Vector3::from(axis).normalize() * h[0];
                    let centre = Vector3::from(c);
                    WorldShape::Capsule {
                        id: "capsule".into(),
                        capsule: Capsule {
                            a: (centre - d).into(),
                            b: (centre + d).into(),
                            radius: 0.02 + h[1] / 3.0,
                        },
                        velocity_m_s: None,
                        bounds: Default::default(),
                    }
                }
            }
        })
}

/// A request from the start pose offset by `dq0`, with named obstacles; None when that start is
/// inside the buffer or outside the joint limits (the property tests assume a safe start; the
/// Panda's start is 0.37 rad from joint 4's limit).
fn safe_request(
    c: &Corrector,
    dq0: [f64; 7],
    qd0: [f64; 7],
    step: [f64; 7],
    obstacles: Vec<WorldShape>,
    params: Params,
) -> Option<Request> {
    let q0 = c.model().home + JointVector::from_column_slice(&dq0);
    let obstacles: Vec<WorldShape> = obstacles
        .into_iter()
        .enumerate()
        .map(|(i, b)| renamed(b, format!("o{i}")))
        .collect();
    let (lo, hi) = (c.model().lower_rad(), c.model().upper_rad());
    let inside = (0..7).all(|i| q0[i] >= lo[i] && q0[i] <= hi[i]);
    if !inside || brute_force_min_distance(c, &q0, &obstacles) < params.buffer_m {
        return None;
    }
    let mut req = request(
        q0,
        JointVector::from_column_slice(&qd0),
        q0 + JointVector::from_column_slice(&step),
        obstacles,
    );
    req.params = params;
    Some(req)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// SAFE-1, SAFE-2: every returned point respects the buffer and the limits, for every
    /// shipped robot.
    #[test]
    fn returned_points_are_safe_and_within_limits(
        robot in 0..shipped_with(7).len(),
        dq0 in proptest::array::uniform7(-0.4f64..0.4),
        qd0 in proptest::array::uniform7(-0.5f64..0.5),
        step in proptest::array::uniform7(-0.3f64..0.3),
        obstacles in proptest::collection::vec(arb_obstacle(), 0..3),
    ) {
        let c = shipped_corrector(robot);
        let params = Params::default();
        let req = safe_request(&c, dq0, qd0, step, obstacles, params.clone());
        prop_assume!(req.is_some(), "start inside the buffer or outside the limits");
        let req = req.expect("assumed");
        let obstacles = &req.obstacles;
        let out = c.correct(&req).expect("valid request");
        prop_assert_ne!(out.status, Status::Failsafe);
        prop_assert_eq!(out.points.len() == params.steps() + 1, out.status == Status::Ok);
        let m = c.model();
        let (lo, hi, vmax) = (m.lower_rad(), m.upper_rad(), m.velocity_limit_rad_s());
        for (k, p) in out.points.iter().enumerate() {
            let q = JointVector::from_column_slice(&p.q_rad);
            let exact = brute_force_min_distance(&c, &q, obstacles);
            prop_assert!(exact >= params.buffer_m, "point {k}: distance {exact} < buffer");
            prop_assert!((exact - p.min_distance_m).abs() < 1e-9, "point {k}: certificate {} vs {exact}", p.min_distance_m);
            for i in 0..7 {
                prop_assert!(q[i] >= lo[i] && q[i] <= hi[i], "point {k} joint {i} outside limits");
                if k > 0 {
                    prop_assert!(p.qd_rad_s[i].abs() <= vmax[i] + 1e-9, "point {k} joint {i} too fast");
                    let prev = out.points[k - 1].q_rad[i];
                    prop_assert!((prev + p.qd_rad_s[i] * params.dt_s - q[i]).abs() < 1e-12);
                }
            }
        }
    }

    /// SAFE-1, SAFE-9: with the controller model every point is safe, is where the controller
    /// takes the arm from the previous point with the point's set-point, and the set-point
    /// leads the arm by at most the controller's limit.
    #[test]
    fn pd_points_are_safe_and_reachable_by_the_controller(
        dq0 in proptest::array::uniform7(-0.4f64..0.4),
        qd0 in proptest::array::uniform7(-0.6f64..0.6),
        step in proptest::array::uniform7(-0.3f64..0.3),
        obstacles in proptest::collection::vec(arb_obstacle(), 0..3),
    ) {
        let c = corrector();
        let params = Params { tracking_model: TrackingModel::Pd, ..Params::default() };
        let req = safe_request(&c, dq0, qd0, step, obstacles, params.clone());
        prop_assume!(req.is_some(), "start inside the buffer");
        let req = req.expect("assumed");
        let obstacles = &req.obstacles;
        let out = c.correct(&req).expect("valid request");
        let r = ControllerReach::new(params.controller_kp, params.controller_damping_ratio, params.setpoint_limit_rad, params.dt_s).expect("valid controller");
        let m = c.model();
        let (lo, hi) = (m.lower_rad(), m.upper_rad());
        for (k, p) in out.points.iter().enumerate().skip(1) {
            let q = JointVector::from_column_slice(&p.q_rad);
            let exact = brute_force_min_distance(&c, &q, obstacles);
            prop_assert!(exact >= params.buffer_m, "point {k}: distance {exact} < buffer");
            prop_assert!((exact - p.min_distance_m).abs() < 1e-9);
            let prev = &out.points[k - 1];
            for i in 0..7 {
                prop_assert!(q[i] >= lo[i] - 1e-9 && q[i] <= hi[i] + 1e-9, "point {k} joint {i} outside limits");
                let delta = p.setpoint_rad[i] - prev.q_rad[i];
                prop_assert!(delta.abs() <= params.setpoint_limit_rad + 1e-9, "point {k} joint {i}: set-point leads by {delta}");
                let q_model = prev.q_rad[i] + r.c * prev.qd_rad_s[i] + r.b * delta;
                let qd_model = r.e * prev.qd_rad_s[i] + r.f * delta;
                prop_assert!((q_model - q[i]).abs() < 1e-9, "point {k} joint {i}: {q_model} vs {}", q[i]);
                prop_assert!((qd_model - p.qd_rad_s[i]).abs() < 1e-9);
            }
        }
    }

    /// SAFE-3: holding still is feasible for the QP of a safe state.
    #[test]
    fn safe_state_keeps_hold_feasible(
        dq0 in proptest::array::uniform7(-0.4f64..0.4),
        obstacles in proptest::collection::vec(arb_obstacle(), 0..3),
    ) {
        let c = corrector();
        let p = Params::default();
        let q = home() + JointVector::from_column_slice(&dq0);
        let here: Clearance = c.clearance(&q, &obstacles, p.influence_m);
        prop_assume!(here.min_distance_m >= p.buffer_m);
        let q_ref = q.add_scalar(0.1);
        let zero = JointVector::zeros();
        let step = Step { q: &q, qd: &zero, reach: None, u_prev: &zero, here: &here, q_ref: &q_ref, qd_ref: &zero, pose_ref: None, failsafe: false };
        let problem = c.step_problem(&p, &step);
        prop_assert!(problem.is_feasible(&JointVector::zeros(), 0.0));
    }
}

/// SAFE-1: an obstacle right in the path, a wall or a forearm, gets the motion corrected, not
/// executed.
#[test]
fn obstacle_in_the_path_is_avoided() {
    let c = corrector();
    let q0 = home();
    let eef = forward(c.model(), &q0)[c.model().eef_link()]
        .translation
        .vector;
    // just beyond the gripper in the direction joint 1 will move it
    let wall = obstacle(
        "wall",
        [eef.x + 0.02, eef.y + 0.13, 0.95],
        [0.1, 0.02, 0.15],
    );
    let forearm = WorldShape::Capsule {
        id: "forearm".into(),
        capsule: Capsule {
            a: [eef.x - 0.15, eef.y + 0.16, eef.z].into(),
            b: [eef.x + 0.15, eef.y + 0.16, eef.z + 0.05].into(),
            radius: 0.04,
        },
        velocity_m_s: None,
        bounds: Default::default(),
    };
    let mut q1 = q0;
    q1[0] -= 0.2;
    for obstacle in [wall, forearm] {
        let alone = c
            .correct(&request(q0, JointVector::zeros(), q1, vec![]))
            .expect("solves");
        let inside = |q: &[f64]| {
            brute_force_min_distance(
                &c,
                &JointVector::from_column_slice(q),
                std::slice::from_ref(&obstacle),
            ) < 0.015
        };
        let start = brute_force_min_distance(&c, &q0, std::slice::from_ref(&obstacle));
        assert!(start > 0.015, "{} starts {start} m away", obstacle.id());
        assert!(
            alone.points.iter().any(|p| inside(&p.q_rad)),
            "{} must stand in the path",
            obstacle.id()
        );
        let out = c
            .correct(&request(
                q0,
                JointVector::zeros(),
                q1,
                vec![obstacle.clone()],
            ))
            .expect("solves");
        assert!(
            out.corrected_steps > 0,
            "{} must change the trajectory",
            obstacle.id()
        );
        for p in &out.points {
            assert!(!inside(&p.q_rad), "SAFE-1 violated by {}", obstacle.id());
        }
    }
}

/// The start pose and a box just under the gripper, touching the peg: a start inside the buffer.
fn home_with_box_at_the_peg(c: &Corrector) -> (JointVector, WorldShape) {
    let q0 = home();
    let eef = forward(c.model(), &q0)[c.model().eef_link()]
        .translation
        .vector;
    (
        q0,
        obstacle("touch", [eef.x, eef.y, eef.z - 0.12], [0.05, 0.05, 0.02]),
    )
}

/// SAFE-4: a start inside the buffer goes to the failsafe and never gets closer.
#[test]
fn start_inside_buffer_goes_to_failsafe() {
    let c = corrector();
    let (q0, touching) = home_with_box_at_the_peg(&c);
    let start = brute_force_min_distance(&c, &q0, std::slice::from_ref(&touching));
    assert!(
        start < 0.015,
        "test setup: the start must be inside the buffer ({start})"
    );
    let out = c
        .correct(&request(q0, JointVector::zeros(), q0, vec![touching]))
        .expect("solves");
    assert_eq!(out.status, Status::Failsafe);
    // The start pose puts the gripper over the right third of the table (y < -0.2)
    assert_eq!(out.target, Target::PresetRight);
    assert!(out.points.len() > 1, "the failsafe trajectory moves");
    for w in out.points.windows(2) {
        assert!(w[1].min_distance_m >= w[0].min_distance_m.min(0.015) - 1e-12);
    }
    let last = out.points.last().expect("points");
    assert!(last.min_distance_m > start, "moved away from the obstacle");
}

/// SAFE-4 with no table (an arm exported from its own file: `table_width_m` 0, no thirds to
/// choose by): the preset nearest to the start in joint space among those clear of the buffer
/// now; one with an obstacle where it would put the eef is passed over for the next nearest.
#[test]
fn with_no_table_the_failsafe_is_the_nearest_clear_preset() {
    let mut model = RobotModel::shipped().expect("model");
    model.failsafe.table_width_m = 0.0;
    let c = Corrector::new(model).expect("corrector");
    let (q0, touching) = home_with_box_at_the_peg(&c);
    let f = c.model().failsafe.clone();
    let mut by_distance = [
        (f.center, Target::PresetCenter),
        (f.left, Target::PresetLeft),
        (f.right, Target::PresetRight),
    ];
    by_distance.sort_by(|a, b| (a.0 - q0).amax().total_cmp(&(b.0 - q0).amax()));
    let out = c
        .correct(&request(
            q0,
            JointVector::zeros(),
            q0,
            vec![touching.clone()],
        ))
        .expect("solves");
    assert_eq!(
        (out.status, out.target),
        (Status::Failsafe, by_distance[0].1)
    );
    // a box where the nearest preset puts the end effector: it is not clear, the next is
    let at = forward(c.model(), &by_distance[0].0)[c.model().eef_link()]
        .translation
        .vector;
    let there = obstacle("there", [at.x, at.y, at.z], [0.03, 0.03, 0.03]);
    let clear = |q: &JointVector| brute_force_min_distance(&c, q, std::slice::from_ref(&there));
    assert!(clear(&by_distance[0].0) < 0.015 && clear(&by_distance[1].0) > 0.015);
    let out = c
        .correct(&request(
            q0,
            JointVector::zeros(),
            q0,
            vec![touching, there],
        ))
        .expect("solves");
    assert_eq!(
        (out.status, out.target),
        (Status::Failsafe, by_distance[1].1)
    );
}

/// SAFE-4: a safe q_last_safe is preferred over the presets.
#[test]
fn failsafe_prefers_a_safe_last_configuration() {
    let c = corrector();
    let (q0, touching) = home_with_box_at_the_peg(&c);
    let mut last_safe = q0;
    last_safe[1] -= 0.3; // lifted
    let mut req = request(q0, JointVector::zeros(), q0, vec![touching]);
    req.q_last_safe = Some(last_safe);
    let out = c.correct(&req).expect("solves");
    assert_eq!(out.status, Status::Failsafe);
    assert_eq!(out.target, Target::LastSafe);
}

/// SAFE-5: the same request gives the same reply, bit for bit.
#[test]
fn same_request_same_reply() {
    let c = corrector();
    let q0 = home();
    let mut q1 = q0;
    q1[0] -= 0.2;
    let wall = obstacle("wall", [-0.2, -0.1, 0.95], [0.1, 0.02, 0.15]);
    let req = request(q0, JointVector::from_element(0.1), q1, vec![wall]);
    let a = serde_json::to_string(&c.correct(&req).expect("a")).expect("json");
    let b = serde_json::to_string(&c.correct(&req).expect("b")).expect("json");
    assert_eq!(a, b);
}

/// SAFE-8: the presets are safe in the empty scene, for every shipped robot (brute force for
/// the 7-joint ones; a 6-joint one's corrector is built, which refuses an unsafe preset).
#[test]
fn presets_are_safe() {
    for c in (0..shipped_with(7).len()).map(shipped_corrector) {
        let f = &c.model().failsafe;
        for q in [f.left, f.center, f.right] {
            assert!(brute_force_min_distance(&c, &q, &[]) >= 0.015);
        }
    }
    let six = shipped_with(6);
    assert_eq!(six, ["ur5e"]);
    for name in six {
        let model = ikinqp::RobotModel::<6>::named(name).expect("model");
        ikinqp::Corrector::new(model).expect("its presets are safe");
    }
}

/// The fixed bodies are the cell file's: a model directory of before (its scene JSON listing
/// them, no cell file) loads with the same environment, a scene that lists them beside a cell
/// file is refused (which would hold?), and a cell of other bodies replaces the model's.
#[test]
fn the_fixed_bodies_come_from_the_cell_file() {
    let files = ikinqp::model::ModelFiles::named("kinova3").expect("shipped");
    let cell: serde_json::Value =
        serde_json::from_str(files.cell.as_deref().expect("a shipped cell")).expect("JSON");
    let mut scene: serde_json::Value = serde_json::from_str(&files.scene).expect("JSON");
    scene["environment"] = cell["environment"].clone();
    let old = RobotModel::from_strs(&files.urdf, &files.srdf, &scene.to_string(), None)
        .expect("a model directory of before");
    let shipped = RobotModel::named("kinova3").expect("shipped");
    assert_eq!(old.environment.len(), shipped.environment.len());
    assert_eq!(old.environment.len(), 4);
    let both = RobotModel::from_strs(
        &files.urdf,
        &files.srdf,
        &scene.to_string(),
        files.cell.as_deref(),
    )
    .expect_err("both");
    assert!(
        both.to_string()
            .contains("the cell file holds the fixed bodies"),
        "{both}"
    );
    let only_the_table = serde_json::json!({"environment": [cell["environment"][0].clone()]});
    let m = RobotModel::from_files(&files.clone().with_cell(only_the_table.to_string()))
        .expect("the table alone");
    assert_eq!(m.environment.len(), 1);
    let unknown = RobotModel::from_files(
        &files
            .clone()
            .with_cell(r#"{"environment": [], "x": 1}"#.into()),
    )
    .expect_err("an unknown field");
    assert!(unknown.to_string().contains("cell JSON"), "{unknown}");
    // a cell's boxes are checked as a request's are, naming the field
    for (field, value, named) in [
        (
            "half_extents_m",
            serde_json::json!([0.4, 0.0, 0.03]),
            "environment[0].half_extents_m[1]",
        ),
        (
            "center_m",
            serde_json::json!([0.0, 1e9, 0.8]),
            "environment[0].center_m[1]",
        ),
        (
            "quat_wxyz",
            serde_json::json!([1.0, 1.0, 0.0, 0.0]),
            "environment[0].quat_wxyz",
        ),
    ] {
        let mut bad = cell["environment"][0].clone();
        bad[field] = value;
        let text = serde_json::json!({"environment": [bad]}).to_string();
        let e = RobotModel::from_files(&files.clone().with_cell(text)).expect_err(field);
        assert!(e.to_string().contains(named), "{e}");
    }
}

/// Shipped models by name, a model directory, and a clear error for anything else.
#[test]
fn models_load_by_name_or_directory() {
    assert_eq!(
        ikinqp::model::shipped_names(),
        [
            "kinova3", "iiwa", "jaco", "panda", "sawyer", "ur5e", "xarm7"
        ]
    );
    let panda = RobotModel::load("panda").expect("panda");
    assert_eq!(panda.joints.len(), 7);
    assert_eq!(panda.joints[5].name, "joint6");
    // the corrector plans the Panda's wrist inside q6 >= 1.1 (task_model.PANDA)
    assert!((panda.lower_rad()[5] - 1.1).abs() < 1e-12);
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/kinova3");
    let from_dir = RobotModel::load(dir.to_str().expect("utf-8")).expect("directory");
    assert_eq!(
        from_dir.self_pairs,
        RobotModel::shipped().expect("shipped").self_pairs
    );
    // the SRDF's disable_collisions leave the pairs the exporter's sampling checks: 19 link
    // pairs (35 capsule pairs) for the Kinova, 13 (54) for the Panda
    assert_eq!(from_dir.self_pairs.len(), 35);
    assert_eq!(panda.self_pairs.len(), 54);
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).expect("model file");
    let bad_srdf =
        r#"<robot name="x"><disable_collisions link1="base" link2="nope" reason="Never"/></robot>"#;
    let e = RobotModel::from_strs(
        &read("kinova3_peg.urdf"),
        bad_srdf,
        &read("kinova3_peg.scene.json"),
        Some(&read("kinova3_peg.cell.json")),
    )
    .expect_err("unknown link");
    assert!(
        e.to_string()
            .contains("SRDF: disable_collisions names unknown link nope"),
        "{e}"
    );
    let e = RobotModel::load("no-such-robot").expect_err("unknown");
    assert!(
        e.to_string()
            .contains("kinova3, iiwa, jaco, panda, sawyer, ur5e, xarm7"),
        "{e}"
    );
}

/// SAFE-7: invalid joint vectors and parameters are rejected, naming the field.
#[test]
fn rejects_bad_input() {
    let c = corrector();
    let q0 = home();
    let mut nan = q0;
    nan[3] = f64::NAN;
    let bad = request(q0, JointVector::zeros(), nan, vec![]);
    assert!(matches!(c.correct(&bad), Err(Error::Invalid { field, .. }) if field == "q1_rad[3]"));
    let mut far = request(q0, JointVector::zeros(), q0, vec![]);
    far.q0[1] = 3.0;
    assert!(matches!(c.correct(&far), Err(Error::Invalid { field, .. }) if field == "q0_rad[1]"));
    let mut p = request(q0, JointVector::zeros(), q0, vec![]);
    p.params.dt_s = 0.0;
    assert!(matches!(c.correct(&p), Err(Error::Invalid { field, .. }) if field == "params.dt_s"));
    p.params = Params {
        t1_s: 0.33,
        ..Params::default()
    };
    assert!(matches!(c.correct(&p), Err(Error::Invalid { field, .. }) if field == "params.t1_s"));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    /// SAFE-12 (the tube): a configuration D = Σ_j drift_j |Δq_j| away from a certified one is
    /// at least certificate − D clear, for every pair (brute force, world and self).
    #[test]
    fn the_drift_tube_bounds_the_clearance_of_a_nearby_configuration(
        q in proptest::array::uniform7(-2.0f64..2.0),
        dq in proptest::array::uniform7(-0.05f64..0.05),
        y in -0.3f64..0.3,
    ) {
        let c = corrector();
        let q = home() + JointVector::from_column_slice(&q) * 0.3;
        let dq = JointVector::from_column_slice(&dq);
        let obstacles = [obstacle("wall", [-0.2, y, 0.95], [0.05, 0.1, 0.1])];
        let drift = JointVector::from_column_slice(&c.correct(&Request {
            q0: q,
            qd0: JointVector::zeros(),
            proposal: Proposal::Joints(q),
            q_last_safe: None,
            obstacles: obstacles.to_vec().into(),
            params: c.default_params(),
        }).expect("corrects").drift_m_per_rad);
        let allowed = drift.dot(&dq.abs());
        let before = brute_force_min_distance(&c, &q, &obstacles);
        let after = brute_force_min_distance(&c, &(q + dq), &obstacles);
        prop_assert!(after >= before - allowed - 1e-9, "{before} - {allowed} > {after}");
    }
}

/// Every point of `out` inside the joint ranges, widened only to a start outside them.
fn assert_inside_the_limits(c: &Corrector, req: &Request, out: &ikinqp::Correction) {
    let limits = c.position_limits(&req.q0);
    for (k, p) in out.points.iter().enumerate() {
        let q = JointVector::from_column_slice(&p.q_rad);
        for i in 0..7 {
            assert!(
                q[i] >= limits.lower[i] && q[i] <= limits.upper[i],
                "point {k}: joint {i} at {} outside [{}, {}] ({:?}, stopped by {:?})",
                q[i],
                limits.lower[i],
                limits.upper[i],
                out.status,
                out.stopped_by
            );
        }
    }
}

/// SAFE-2: a start 0.02 rad inside joint 1's upper limit moving at it at 0.99 rad/s (inside its
/// velocity limit), the policy proposing to go on, cannot be stopped inside the limit: it was
/// answered `ok` with points up to 0.07 rad past it; now the trajectory ends before it, says so and names the joint. So too
/// with a controller too soft to brake within the plan (kp 0.1, 1 s steps), which went 2.9 rad
/// past joint 2's limit as a failsafe.
#[test]
fn a_start_that_cannot_stop_inside_a_limit_ends_before_it_naming_the_joint() {
    let c = corrector();
    let hi = c.model().upper_rad();
    let mut q0 = JointVector::from_column_slice(&[0.5, 0.25, 0.0, 2.0, 0.0, 1.0, -1.5]);
    q0[0] = hi[0] - 0.02;
    let mut qd0 = JointVector::zeros();
    qd0[0] = 0.99;
    let mut req = request(q0, qd0, q0.add_scalar(0.1), vec![]);
    req.params = c.default_params(); // the arm's position controller (pd)
    let out = c.correct(&req).expect("valid");
    assert_eq!(out.status, Status::Truncated);
    assert_eq!(
        out.stopped_by,
        format!("joint {} upper limit", c.model().joints[0].name)
    );
    assert_inside_the_limits(&c, &req, &out);

    let mut soft = request(home(), JointVector::zeros(), home(), vec![]);
    soft.q0[1] = hi[1] - 0.3;
    soft.qd0[1] = 1.0;
    soft.proposal = Proposal::Joints(soft.q0);
    soft.params = c.default_params();
    soft.params.controller_kp = 0.1;
    soft.params.dt_s = 1.0;
    soft.params.t1_s = 5.0;
    let out = c.correct(&soft).expect("valid");
    assert_ne!(out.status, Status::Ok);
    assert!(out.stopped_by.starts_with("joint "), "{}", out.stopped_by);
    assert_inside_the_limits(&c, &soft, &out);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// SAFE-2 near the limits: a start within 0.2 rad of a joint's limit, moving at it at up to
    /// the velocity limit, with any proposal: no point outside a limit, ever; a trajectory cut
    /// short by one names a joint.
    #[test]
    fn no_point_leaves_a_limit_from_starts_moving_at_it(
        joint in 0usize..7,
        upper in proptest::bool::ANY,
        inside in 0.0f64..0.2,
        speed in 0.0f64..1.0,
        step in proptest::array::uniform7(-0.3f64..0.3),
        tracking in proptest::bool::ANY,
    ) {
        let c = corrector();
        let m = c.model();
        let (lo, hi, vmax) = (m.lower_rad(), m.upper_rad(), m.velocity_limit_rad_s());
        let mut q0 = home();
        let mut qd0 = JointVector::zeros();
        let sign = if upper { 1.0 } else { -1.0 };
        q0[joint] = if upper { hi[joint] - inside } else { lo[joint] + inside };
        qd0[joint] = sign * speed * vmax[joint];
        let mut req = request(q0, qd0, q0 + JointVector::from_column_slice(&step), vec![]);
        req.params = c.default_params();
        if tracking {
            req.params.tracking_model = TrackingModel::Velocity;
        }
        prop_assume!(brute_force_min_distance(&c, &q0, &[]) >= req.params.buffer_m);
        let out = c.correct(&req).expect("valid request");
        assert_inside_the_limits(&c, &req, &out);
        if out.stopped_by.starts_with("joint ") {
            prop_assert_ne!(out.status, Status::Ok);
        }
        prop_assert_eq!(out.stopped_by.is_empty(), out.points.len() == req.params.steps() + 1);
    }
}
