//! Detours (issue 33): the planner finds a way around a box that blocks the straight path,
//! every configuration of it keeps its clearance (checked finely, by brute force), the same
//! request gives the same path, and free space gives the straight line.

mod common;
use common::*;

use ikinqp::detour::{DetourRequest, NoDetour};
use ikinqp::geometry::WorldShape;
use ikinqp::kinematics::forward;
use ikinqp::{Corrector, Params};

/// Home, and home with the base turned 1.4 rad (the gripper swings across the table).
fn start_and_goal() -> (JointVector, JointVector) {
    let q0 = home();
    let mut goal = q0;
    goal[0] -= 1.4;
    (q0, goal)
}

/// A 10 × 12 × 20 cm box where the gripper is half way between `a` and `b`.
fn box_in_the_way(c: &Corrector, a: &JointVector, b: &JointVector) -> WorldShape {
    let mid = (a + b) * 0.5;
    let eef = forward(c.model(), &mid)[c.model().eef_link()]
        .translation
        .vector;
    obstacle("red", [eef.x, eef.y, eef.z], [0.05, 0.06, 0.1])
}

fn request(q0: JointVector, goal: JointVector, obstacles: Vec<WorldShape>) -> DetourRequest {
    DetourRequest {
        q0,
        goal,
        tool_point_m: nalgebra::Vector3::zeros(),
        obstacles: obstacles.into(),
        params: Params {
            detour_max_iterations: 2000,
            ..Params::default()
        },
    }
}

/// Every configuration along the path, at 0.005 rad steps of the largest joint, at least
/// `floor_m` from everything (brute force, not the planner's own check).
fn assert_path_clear(c: &Corrector, path: &[JointVector], obstacles: &[WorldShape], floor_m: f64) {
    for (k, w) in path.windows(2).enumerate() {
        let d = w[1] - w[0];
        let n = (d.amax() / 0.005).ceil().max(1.0) as usize;
        for i in 0..=n {
            let q = w[0] + d * (i as f64 / n as f64);
            let clear = brute_force_min_distance(c, &q, obstacles);
            assert!(
                clear >= floor_m,
                "edge {k} at {i}/{n}: {clear} m < {floor_m} m"
            );
        }
    }
}

#[test]
fn a_detour_goes_around_a_box_that_blocks_the_straight_path() {
    let c = corrector();
    let (q0, goal) = start_and_goal();
    let red = box_in_the_way(&c, &q0, &goal);
    let obstacles = vec![red];
    // the straight path is blocked: some configuration on it is inside the box
    let mid = (q0 + goal) * 0.5;
    assert!(brute_force_min_distance(&c, &mid, &obstacles) < 0.0);
    let req = request(q0, goal, obstacles.clone());
    let detour = c
        .plan_detour(&req, &|| true)
        .expect("valid")
        .expect("a way around");
    let path = &detour.waypoints;
    assert_eq!(path.first(), Some(&q0));
    assert_eq!(path.last(), Some(&goal));
    assert!(path.len() > 2, "not the straight line");
    let required = req.params.buffer_m + req.params.detour_clearance_m;
    for (q, c_m) in path.iter().zip(&detour.clearances_m) {
        assert!(distance_to(&c, q, &obstacles) >= required, "{c_m}");
        assert!(*c_m >= req.params.buffer_m, "{c_m}");
        assert!((brute_force_min_distance(&c, q, &obstacles) - c_m).abs() < 1e-9);
    }
    // between samples the drift bound leaves it at most the clearance it had to spare, and
    // never less than the minimum step's worth: the buffer itself always holds
    assert_path_clear(&c, path, &obstacles, req.params.buffer_m);
    // SAFE-5: the same request, the same path
    let again = c
        .plan_detour(&req, &|| true)
        .expect("valid")
        .expect("found");
    assert_eq!(again, detour);
    println!(
        "detour: {} waypoints, {} iterations, {} checks",
        path.len(),
        detour.iterations,
        detour.checks
    );
}

#[test]
fn free_space_gives_the_straight_line_and_bad_ends_say_why() {
    let c = corrector();
    let (q0, goal) = start_and_goal();
    let detour = c
        .plan_detour(&request(q0, goal, vec![]), &|| true)
        .expect("valid")
        .expect("found");
    assert_eq!(detour.waypoints, vec![q0, goal]);
    let red = box_in_the_way(&c, &q0, &q0);
    let from_inside = c.plan_detour(&request(q0, goal, vec![red.clone()]), &|| true);
    assert_eq!(from_inside.expect("valid"), Err(NoDetour::StartInvalid));
    let into = c.plan_detour(&request(goal, q0, vec![red]), &|| true);
    assert_eq!(into.expect("valid"), Err(NoDetour::GoalInvalid));
    // a goal beyond the joint limits is no error (an imagined goal may lie a little past one and
    // is moved inside); one no configuration near it can reach keeps the margin: goal_invalid
    let mut beyond = goal;
    beyond[1] = 9.0;
    let out = c.plan_detour(&request(q0, beyond, vec![]), &|| true);
    assert_eq!(out.expect("valid"), Err(NoDetour::GoalInvalid));
    let mut bad = goal;
    bad[2] = f64::NAN;
    let err = c
        .plan_detour(&request(q0, bad, vec![]), &|| true)
        .expect_err("refused");
    assert!(err.to_string().contains("goal_rad[2]"), "{err}");
    // a deadline ends the search with an error, as a correction's does
    let (q0, goal) = start_and_goal();
    let red = box_in_the_way(&c, &q0, &goal);
    let late = c.plan_detour(&request(q0, goal, vec![red]), &|| false);
    assert!(
        matches!(late, Err(ikinqp::Error::Deadline { .. })),
        "{late:?}"
    );
}

#[test]
fn a_box_at_rest_that_could_move_is_planned_around_where_the_next_step_has_it() {
    // A pushed box that has come to rest in the way (moving-box, issue 33): measured still,
    // declared able to move at 0.25 m/s and 1 m/s². The arm stopped at its buffer keeps that
    // from where the box can be during the next control step; grown by all its speed bound
    // allows over the horizon (0.125 m) the box would swallow the start.
    let c = corrector();
    let (q0, goal) = start_and_goal();
    let fixed = box_in_the_way(&c, &q0, &goal);
    let WorldShape::Box(b) = &fixed else {
        unreachable!()
    };
    // slide the box towards the start's gripper until 3 cm of clearance are left
    let eef = forward(c.model(), &q0)[c.model().eef_link()]
        .translation
        .vector;
    let towards = (eef - b.world_from_box.translation.vector).normalize();
    let at = |s: f64| {
        let mut moved = b.clone();
        moved.world_from_box.translation.vector += towards * s;
        WorldShape::Box(moved)
    };
    let (mut lo, mut hi) = (0.0, (eef - b.world_from_box.translation.vector).norm());
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if distance_to(&c, &q0, &[at(mid)]) > 0.03 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let WorldShape::Box(rest) = at(lo) else {
        unreachable!()
    };
    let still = WorldShape::Box(rest.moving(nalgebra::Vector3::zeros()).bounded(
        ikinqp::motion::MotionBounds {
            max_speed_m_s: Some(0.25),
            max_accel_m_s2: Some(1.0),
        },
    ));
    let req = request(q0, goal, vec![still.clone()]);
    let detour = c
        .plan_detour(&req, &|| true)
        .expect("valid")
        .expect("a way around the box where it is");
    assert!(detour.waypoints.len() > 2, "not the straight line");
    assert_path_clear(&c, &detour.waypoints, &[still], req.params.buffer_m);
}
