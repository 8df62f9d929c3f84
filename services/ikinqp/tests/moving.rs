//! SAFE-14: obstacles that move. The corrector plans each step against where a moving obstacle
//! can be during it (its measured velocity, off by at most `obstacle_accel_m_s2` of acceleration
//! nobody modelled); these tests move the obstacles along motions inside that assumption and
//! check every returned point against every pose they take, by brute force.

mod common;
use common::*;
use ikinqp::Proposal;

use ikinqp::geometry::{BoxShape, Capsule, WorldShape};
use ikinqp::kinematics::forward;
use ikinqp::model::box_pose;
use ikinqp::motion::Assumption;
use ikinqp::{Corrector, Params, Request, Status, Target};
use nalgebra::{Point3, Vector3};
use proptest::prelude::*;

/// A moving obstacle with the acceleration it really has (constant, per end for a capsule).
#[derive(Debug, Clone)]
struct Mover {
    shape: WorldShape,
    accel_m_s2: [Vector3<f64>; 2],
}

impl Mover {
    /// Where it really is at time t: measured pose + velocity·t + ½·acceleration·t².
    fn at(&self, t_s: f64) -> WorldShape {
        let off = |v: &Vector3<f64>, a: &Vector3<f64>| v * t_s + a * (0.5 * t_s * t_s);
        match &self.shape {
            WorldShape::Box(b) => {
                let v = b.velocity_m_s.expect("moving");
                let mut pose = b.world_from_box;
                pose.translation.vector += off(&v, &self.accel_m_s2[0]);
                WorldShape::Box(BoxShape::new(b.id.clone(), pose, b.half_extents_m))
            }
            WorldShape::Capsule {
                id,
                capsule,
                velocity_m_s,
                ..
            } => {
                let [va, vb] = velocity_m_s.expect("moving");
                WorldShape::Capsule {
                    id: id.clone(),
                    capsule: Capsule {
                        a: capsule.a + off(&va, &self.accel_m_s2[0]),
                        b: capsule.b + off(&vb, &self.accel_m_s2[1]),
                        radius: capsule.radius,
                    },
                    velocity_m_s: None,
                    bounds: Default::default(),
                }
            }
        }
    }
}

fn vector(v: [f64; 3], scale: f64) -> Vector3<f64> {
    Vector3::from(v) * scale
}

/// A box or a forearm-sized capsule over the table moving at up to `speed_m_s` (a capsule's
/// ends independently, so it turns too), accelerating by up to `accel_m_s2`.
fn arb_mover(speed_m_s: f64, accel_m_s2: f64) -> impl Strategy<Value = Mover> {
    (
        proptest::array::uniform3(0.0f64..1.0),
        proptest::array::uniform3(0.02f64..0.1),
        proptest::bool::ANY,
        proptest::array::uniform3(-1.0f64..1.0),
        proptest::array::uniform3(-1.0f64..1.0),
        proptest::array::uniform3(-1.0f64..1.0),
        proptest::array::uniform3(-1.0f64..1.0),
    )
        .prop_map(move |(u, h, capsule, v1, v2, a1, a2)| {
            let c = Vector3::new(-0.45 + 0.5 * u[0], -0.45 + 0.9 * u[1], 0.85 + 0.3 * u[2]);
            // within the unit ball, so each speed and acceleration stays inside its bound
            let unit = |v: [f64; 3]| vector(v, 1.0 / 3f64.sqrt());
            let accel_m_s2 = [unit(a1) * accel_m_s2, unit(a2) * accel_m_s2];
            let shape = if capsule {
                let d = vector(h, 1.0);
                WorldShape::Capsule {
                    id: "arm".into(),
                    capsule: Capsule {
                        a: Point3::from(c - d),
                        b: Point3::from(c + d),
                        radius: 0.03 + h[1] / 4.0,
                    },
                    velocity_m_s: Some([unit(v1) * speed_m_s, unit(v2) * speed_m_s]),
                    bounds: Default::default(),
                }
            } else {
                WorldShape::Box(
                    BoxShape::new(
                        "cart".into(),
                        box_pose(c.into(), [1.0, 0.0, 0.0, 0.0]),
                        vector(h, 1.0),
                    )
                    .moving(unit(v1) * speed_m_s),
                )
            };
            Mover { shape, accel_m_s2 }
        })
}

/// Times at which the tests look at an interval: its ends and three points inside.
fn samples(t0_s: f64, t1_s: f64) -> impl Iterator<Item = f64> {
    (0..=4).map(move |i| t0_s + (t1_s - t0_s) * f64::from(i) / 4.0)
}

fn world_at(movers: &[Mover], t_s: f64) -> Vec<WorldShape> {
    movers.iter().map(|m| m.at(t_s)).collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// The swept shape holds every pose the obstacle takes over the interval: no robot capsule
    /// is nearer to any of them than to it.
    #[test]
    fn the_swept_shape_holds_every_pose_over_its_interval(
        mover in arb_mover(1.0, 8.0),
        t in proptest::array::uniform2(0.0f64..0.6),
        probe in proptest::array::uniform6(-0.6f64..0.6),
        radius in 0.01f64..0.08,
    ) {
        let (t0, t1) = (t[0].min(t[1]), t[0].max(t[1]));
        let swept = mover.shape.swept(t0, t1, 8.0);
        let c = Capsule {
            a: Point3::new(probe[0], probe[1], 1.0 + probe[2]),
            b: Point3::new(probe[3], probe[4], 1.0 + probe[5]),
            radius,
        };
        let bound = swept.proximity(&c, 100.0).expect("near").distance_m;
        for tau in samples(t0, t1) {
            let d = mover.at(tau).proximity(&c, 100.0).expect("near").distance_m;
            prop_assert!(d >= bound - 1e-9, "at {tau} s: {d} < swept {bound}");
        }
    }
}

/// No bigger than it must be: a ball-ended obstacle heading straight for a probe, accelerating
/// towards it at the bound, is exactly as near at the interval's end as its swept shape.
#[test]
fn the_swept_shape_is_tight_for_motion_straight_at_the_probe() {
    let towards = Vector3::new(-1.0, 0.0, 0.0);
    let (speed, accel) = (0.4, 5.0);
    let capsule = |x: f64| Capsule {
        a: Point3::new(x, 0.0, 1.0),
        b: Point3::new(x, 0.0, 1.0),
        radius: 0.05,
    };
    let mover = Mover {
        shape: WorldShape::Capsule {
            id: "hand".into(),
            capsule: capsule(1.0),
            velocity_m_s: Some([towards * speed; 2]),
            bounds: Default::default(),
        },
        accel_m_s2: [towards * accel; 2],
    };
    let probe = capsule(0.0);
    for (t0, t1) in [(0.0, 0.05), (0.2, 0.25), (0.45, 0.5)] {
        let swept = mover.shape.swept(t0, t1, accel);
        let bound = swept.proximity(&probe, 10.0).expect("near").distance_m;
        let end = mover
            .at(t1)
            .proximity(&probe, 10.0)
            .expect("near")
            .distance_m;
        assert!(
            (end - bound).abs() < 1e-9,
            "[{t0}, {t1}]: {end} vs swept {bound}"
        );
    }
}

fn request(q0: JointVector, q1: JointVector, obstacles: Vec<WorldShape>) -> Request {
    Request {
        q0,
        qd0: JointVector::zeros(),
        proposal: Proposal::Joints(q1),
        q_last_safe: None,
        obstacles: obstacles.into(),
        params: Params::default(),
    }
}

/// SAFE-14 for what it assumes: a certified point (status ok or truncated) keeps the buffer
/// from every pose a moving obstacle takes during its step; an evading or failsafe one is no
/// closer to them than the step's start was to where they could be.
fn check_points(c: &Corrector, req: &Request, movers: &[Mover]) -> Result<Status, TestCaseError> {
    check_points_against(c, req, &|t| world_at(movers, t))
}

/// [`check_points`] against the obstacles `truth(t)` says there are at time t.
fn check_points_against(
    c: &Corrector,
    req: &Request,
    truth: &dyn Fn(f64) -> Vec<WorldShape>,
) -> Result<Status, TestCaseError> {
    let out = c.correct(req).expect("valid request");
    let p = &req.params;
    for k in 1..out.points.len() {
        let (t0, t1) = (out.points[k - 1].t_s, out.points[k].t_s);
        let q = JointVector::from_column_slice(&out.points[k].q_rad);
        let floor = if matches!(out.status, Status::Evading | Status::Failsafe) {
            let before = JointVector::from_column_slice(&out.points[k - 1].q_rad);
            let swept = c.step_world(req, k - 1);
            brute_force_min_distance(c, &before, &swept).min(p.buffer_m)
        } else {
            p.buffer_m
        };
        for tau in samples(t0, t1) {
            let d = brute_force_min_distance(c, &q, &truth(tau));
            prop_assert!(
                d >= floor - 1e-9,
                "{:?}: point {k} is {d} m from the obstacles at {tau} s (floor {floor})",
                out.status
            );
        }
    }
    Ok(out.status)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Obstacles moving at up to 0.5 m/s and accelerating at up to the assumed bound never
    /// come within the buffer of a certified point during its step.
    #[test]
    fn certified_points_keep_the_buffer_from_moving_obstacles(
        dq0 in proptest::array::uniform7(-0.3f64..0.3),
        step in proptest::array::uniform7(-0.3f64..0.3),
        movers in proptest::collection::vec(arb_mover(0.5, Params::default().obstacle_accel_m_s2), 1..3),
    ) {
        let c = corrector();
        let q0 = home() + JointVector::from_column_slice(&dq0);
        let movers: Vec<Mover> = movers
            .into_iter()
            .enumerate()
            .map(|(i, mut m)| {
                match &mut m.shape {
                    WorldShape::Box(b) => b.id = format!("o{i}"),
                    WorldShape::Capsule { id, .. } => *id = format!("o{i}"),
                }
                m
            })
            .collect();
        let shapes: Vec<WorldShape> = movers.iter().map(|m| m.shape.clone()).collect();
        prop_assume!(brute_force_min_distance(&c, &q0, &shapes) >= Params::default().buffer_m);
        let (lo, hi) = (c.model().lower_rad(), c.model().upper_rad());
        prop_assume!((0..7).all(|i| q0[i] >= lo[i] && q0[i] <= hi[i]));
        let mut req = request(q0, q0 + JointVector::from_column_slice(&step), shapes);
        // the fastest they get over the plan (0.5 m/s + 0.5 s of the acceleration bound)
        req.params.obstacle_speed_m_s = 0.5 + 0.5 * req.params.obstacle_accel_m_s2;
        check_points(&c, &req, &movers)?;
    }

    /// Obstacles at a constant velocity of up to 0.5 m/s with that as their declared speed
    /// bound: later steps are planned against where they can get to at that speed (tighter
    /// than the acceleration bound there), and certified points still keep the buffer.
    #[test]
    fn certified_points_keep_the_buffer_from_obstacles_within_their_speed_bound(
        dq0 in proptest::array::uniform7(-0.3f64..0.3),
        step in proptest::array::uniform7(-0.3f64..0.3),
        mover in arb_mover(0.5, 0.0),
    ) {
        let c = corrector();
        let q0 = home() + JointVector::from_column_slice(&dq0);
        let shapes = vec![mover.shape.clone()];
        prop_assume!(brute_force_min_distance(&c, &q0, &shapes) >= Params::default().buffer_m);
        let (lo, hi) = (c.model().lower_rad(), c.model().upper_rad());
        prop_assume!((0..7).all(|i| q0[i] >= lo[i] && q0[i] <= hi[i]));
        let mut req = request(q0, q0 + JointVector::from_column_slice(&step), shapes);
        req.params.obstacle_speed_m_s = 0.5;
        check_points(&c, &req, &[mover])?;
    }
}

/// Speed bound 0.5 m/s, acceleration bound 5 m/s².
const A_5_0P5: Assumption = Assumption {
    max_speed_m_s: 0.5,
    max_accel_m_s2: 5.0,
};

/// The enclosure is the tighter of the two: at the last step of a plan, a slow obstacle is
/// bounded by its speed (0.5 m/s · 0.5 s), not by the acceleration bound (½ · 5 · 0.5²).
#[test]
fn the_speed_bound_takes_over_where_it_is_tighter() {
    let hand = WorldShape::Capsule {
        id: "hand".into(),
        capsule: Capsule {
            a: Point3::new(0.0, 0.0, 1.0),
            b: Point3::new(0.1, 0.0, 1.0),
            radius: 0.04,
        },
        velocity_m_s: Some([Vector3::new(0.0, 0.1, 0.0); 2]),
        bounds: Default::default(),
    };
    let radius = |w: WorldShape| match w {
        WorldShape::Capsule { capsule, .. } => capsule.radius,
        WorldShape::Box(_) => unreachable!(),
    };
    let last = hand.enclosure(0.45, 0.5, A_5_0P5);
    assert!((radius(last) - (0.04 + 0.25)).abs() < 1e-12);
    let first = hand.enclosure(0.0, 0.05, A_5_0P5);
    assert_eq!(first, hand.swept(0.0, 0.05, 5.0));
    // tight: coming straight at a probe at the bound, it is exactly as near as the enclosure
    let ball = |x: f64| Capsule {
        a: Point3::new(x, 0.0, 1.0),
        b: Point3::new(x, 0.0, 1.0),
        radius: 0.05,
    };
    let coming = WorldShape::Capsule {
        id: "hand".into(),
        capsule: ball(1.0),
        velocity_m_s: Some([Vector3::new(-0.1, 0.0, 0.0); 2]),
        bounds: Default::default(),
    };
    let near = |w: &WorldShape| w.proximity(&ball(0.0), 10.0).expect("near").distance_m;
    let at_bound = WorldShape::Capsule {
        id: "hand".into(),
        capsule: ball(1.0 - 0.5 * 0.5),
        velocity_m_s: None,
        bounds: Default::default(),
    };
    let bound = near(&coming.enclosure(0.45, 0.5, A_5_0P5));
    assert!(
        (bound - near(&at_bound)).abs() < 1e-9,
        "{bound} vs {}",
        near(&at_bound)
    );
}

/// A forearm lying along x beside the gripper (+y), its nearest point `gap_m` from the arm's
/// shapes at q0: moving at `velocity` (both ends), and the same standing still.
fn forearm_beside_gripper(
    c: &Corrector,
    q0: &JointVector,
    gap_m: f64,
    velocity: Vector3<f64>,
) -> (WorldShape, WorldShape) {
    let eef = forward(c.model(), q0)[c.model().eef_link()]
        .translation
        .vector;
    let probe = |y: f64, velocity_m_s| WorldShape::Capsule {
        id: "forearm".into(),
        capsule: Capsule {
            a: Point3::new(eef.x - 0.15, y, eef.z),
            b: Point3::new(eef.x + 0.15, y, eef.z),
            radius: 0.04,
        },
        velocity_m_s,
        bounds: Default::default(),
    };
    let mut y = eef.y + 0.3;
    while distance_to(c, q0, &[probe(y, None)]) > gap_m {
        y -= 0.001;
    }
    (probe(y, Some([velocity, velocity])), probe(y, None))
}

/// The reply retreats (target retreat, with `status`): it moves, ends more than 1 cm farther
/// from where the forearm was than it started, and the forearm, going on at its velocity, never
/// catches a point closer than its step's start.
fn assert_it_retreats(
    c: &Corrector,
    req: &Request,
    forearm: WorldShape,
    still: WorldShape,
    status: Status,
) {
    let out = c.correct(req).expect("valid");
    assert_eq!(
        (out.status, out.target),
        (status, Target::Retreat),
        "{out:?}"
    );
    assert!(out.points.len() > 1, "it moves");
    let last = JointVector::from_column_slice(&out.points.last().expect("points").q_rad);
    let still = [still];
    let (d0, d1) = (
        distance_to(c, &req.q0, &still),
        distance_to(c, &last, &still),
    );
    assert!(d1 > d0 + 0.01, "retreated from {d0} to {d1} m");
    let movers = [Mover {
        shape: forearm,
        accel_m_s2: [Vector3::zeros(); 2],
    }];
    assert_eq!(check_points(c, req, &movers).expect("SAFE-14"), status);
}

/// A forearm 4 cm from the gripper coming at it at 0.5 m/s: no move of the arm keeps the
/// buffer during the first step, so the arm evades, along the greatest gain in clearance, and
/// ends farther from where the forearm was than it started.
#[test]
fn an_obstacle_the_arm_cannot_outrun_makes_it_retreat() {
    let c = corrector();
    let q0 = home();
    let (forearm, still) = forearm_beside_gripper(&c, &q0, 0.04, Vector3::new(0.0, -0.5, 0.0));
    let mut q1 = q0;
    q1[0] += 0.1;
    let req = request(q0, q1, vec![forearm.clone()]);
    assert_it_retreats(&c, &req, forearm, still.clone(), Status::Evading);
    // the same forearm standing still is simply avoided
    let calm = request(q0, q1, vec![still]);
    assert_ne!(c.correct(&calm).expect("valid").status, Status::Evading);
}

/// A forearm already inside the buffer, 1 cm from the gripper and coming on at 0.3 m/s: the
/// failsafe retreats from it (target retreat, no point closer to where it can be than its
/// step's start) and ends farther from it, instead of heading for a preset that may lie in
/// its way; the same capsule standing still sends the arm to a preset as before.
#[test]
fn inside_the_buffer_of_a_moving_obstacle_the_failsafe_retreats_from_it() {
    let c = corrector();
    let q0 = home();
    let (forearm, still) = forearm_beside_gripper(&c, &q0, 0.01, Vector3::new(0.0, -0.3, 0.0));
    let req = request(q0, q0, vec![forearm.clone()]);
    assert_it_retreats(&c, &req, forearm, still.clone(), Status::Failsafe);
    let out = c.correct(&request(q0, q0, vec![still])).expect("valid");
    assert_eq!(out.status, Status::Failsafe);
    assert!(
        matches!(
            out.target,
            Target::PresetLeft | Target::PresetCenter | Target::PresetRight
        ),
        "{:?}",
        out.target
    );
}

/// A proposal that turns the arm's base 0.2 rad from home, and a forearm lying across the
/// gripper's way `beyond_m` beyond where the proposal takes it, coming back along it at 0.2 m/s.
fn forearm_ahead(c: &Corrector, beyond_m: f64) -> (JointVector, JointVector, WorldShape) {
    let q0 = home();
    let eef_at = |q: &JointVector| {
        forward(c.model(), q)[c.model().eef_link()]
            .translation
            .vector
    };
    let mut q1 = q0;
    q1[0] += 0.2;
    let (e0, e1) = (eef_at(&q0), eef_at(&q1));
    let ahead = (e1 - e0).normalize();
    let across = Vector3::new(-ahead.y, ahead.x, 0.0).normalize() * 0.15;
    let centre = e1 + ahead * beyond_m;
    let forearm = WorldShape::Capsule {
        id: "forearm".into(),
        capsule: Capsule {
            a: Point3::from(centre - across),
            b: Point3::from(centre + across),
            radius: 0.04,
        },
        velocity_m_s: Some([-ahead * 0.2; 2]),
        bounds: Default::default(),
    };
    (q0, q1, forearm)
}

/// The reply to `req`, asserted to be `expected` (status, target), its points checked by brute
/// force against `shape` going on at its measured velocity (SAFE-14).
fn checked_reply(
    c: &Corrector,
    req: &Request,
    shape: WorldShape,
    expected: (Status, Target),
) -> ikinqp::Correction {
    let out = c.correct(req).expect("valid");
    assert_eq!((out.status, out.target), expected, "{out:?}");
    let movers = [Mover {
        shape,
        accel_m_s2: [Vector3::zeros(); 2],
    }];
    assert_eq!(check_points(c, req, &movers).expect("SAFE-14"), expected.0);
    out
}

/// The reply to `req` with its parameters changed by `change`, checked to be `expected`.
fn reply_with(
    c: &Corrector,
    req: &Request,
    change: impl FnOnce(&mut Params),
    expected: (Status, Target),
) -> ikinqp::Correction {
    let mut changed = req.clone();
    change(&mut changed.params);
    let out = c.correct(&changed).expect("valid");
    assert_eq!((out.status, out.target), expected, "{out:?}");
    out
}

/// The reply to `req` with giving way off (`yield_below_steps = 0`): merely truncated.
fn without_giving_way(c: &Corrector, req: &Request) -> ikinqp::Correction {
    let off = |p: &mut Params| p.yield_below_steps = 0;
    reply_with(c, req, off, (Status::Truncated, Target::Policy))
}

/// A forearm 12 cm beyond where the proposal takes the gripper, coming back at 0.2 m/s: the
/// policy's plan is cut short, holding still is certified for longer, so the arm yields
/// (evading, target hold) and waits where it is; with yielding off it is merely truncated.
#[test]
fn a_person_in_the_way_makes_the_arm_wait() {
    let c = corrector();
    let (q0, q1, forearm) = forearm_ahead(&c, 0.12);
    let req = request(q0, q1, vec![forearm.clone()]);
    let out = checked_reply(&c, &req, forearm, (Status::Evading, Target::Hold));
    let last = JointVector::from_column_slice(&out.points.last().expect("points").q_rad);
    assert!(
        (last - q0).amax() < 0.05,
        "it holds near where it was: {last:?}"
    );
    let plain = without_giving_way(&c, &req);
    assert!(plain.points.len() < out.points.len());
}

/// A forearm 18 cm beyond, standing still (measured at rest, below `yield_min_speed_m_s`): it
/// cuts the plan short as well, but it would not pass, so the arm does not wait for it and
/// goes on with its plan, cut short and certified against wherever the forearm can get to
/// (truncated, target policy); yielding to any moving obstacle (`yield_min_speed_m_s = 0`)
/// holds the arm, holding still being certified for longer. A person standing beside the
/// target held the arm there for the rest of the episode (handover, tuning seeds).
#[test]
fn a_person_standing_in_the_way_does_not_hold_the_arm() {
    let c = corrector();
    let (q0, q1, forearm) = forearm_ahead(&c, 0.18);
    let WorldShape::Capsule { id, capsule, .. } = forearm else {
        unreachable!("a capsule")
    };
    let standing = WorldShape::Capsule {
        id,
        capsule,
        velocity_m_s: Some([Vector3::zeros(); 2]),
        bounds: Default::default(),
    };
    let req = request(q0, q1, vec![standing.clone()]);
    let out = checked_reply(&c, &req, standing, (Status::Truncated, Target::Policy));
    let any = |p: &mut Params| p.yield_min_speed_m_s = 0.0;
    let waits = reply_with(&c, &req, any, (Status::Evading, Target::Hold));
    assert!(waits.points.len() > out.points.len());
}

/// A forearm 9 cm from the gripper coming at it at 0.35 m/s (assumed no faster than 0.45 m/s),
/// the proposal turning the base 0.1 rad: the policy's plan is cut short, and holding still is
/// cut as soon, since the forearm keeps coming; backing away along the greatest gain in
/// clearance is certified at least as long, so the arm backs away now (evading, target
/// retreat, every point keeping the buffer from every pose the forearm takes during its step)
/// instead of going on into the forearm's way until no step is left. With yielding off it is
/// merely truncated, and ends nearer the forearm.
#[test]
fn a_person_coming_on_makes_the_arm_back_away_before_it_is_cornered() {
    let c = corrector();
    let q0 = home();
    let (forearm, still) = forearm_beside_gripper(&c, &q0, 0.09, Vector3::new(0.0, -0.35, 0.0));
    let mut q1 = q0;
    q1[0] += 0.1;
    let mut req = request(q0, q1, vec![forearm.clone()]);
    req.params.obstacle_speed_m_s = 0.45;
    let out = checked_reply(&c, &req, forearm, (Status::Evading, Target::Retreat));
    assert!(out.points.len() > 1, "it moves");
    assert!(
        out.points
            .iter()
            .all(|pt| pt.min_distance_m >= req.params.buffer_m),
        "each point is certified as in ok"
    );
    let plain = without_giving_way(&c, &req);
    let end = |c: &ikinqp::Correction| {
        JointVector::from_column_slice(&c.points.last().expect("points").q_rad)
    };
    let still = [still];
    let (away, on) = (
        distance_to(&c, &end(&out), &still),
        distance_to(&c, &end(&plain), &still),
    );
    assert!(
        away > on,
        "backing away ends {away} m from the forearm, going on {on} m"
    );
}

/// Fixed obstacles are planned exactly as before: a velocity of zero is a standing person (the
/// acceleration bound still applies), no velocity a fixed thing.
#[test]
fn only_obstacles_with_a_velocity_are_predicted() {
    let c = corrector();
    let q0 = home();
    let eef = forward(c.model(), &q0)[c.model().eef_link()]
        .translation
        .vector;
    let fixed = obstacle(
        "wall",
        [eef.x + 0.02, eef.y + 0.13, 0.95],
        [0.1, 0.02, 0.15],
    );
    let standing = match fixed.clone() {
        WorldShape::Box(b) => WorldShape::Box(b.moving(Vector3::zeros())),
        other => other,
    };
    let mut q1 = q0;
    q1[0] -= 0.2;
    let a = c
        .correct(&request(q0, q1, vec![fixed.clone()]))
        .expect("valid");
    let same = c.correct(&request(q0, q1, vec![fixed])).expect("valid");
    assert_eq!(a, same);
    let b = c
        .correct(&request(q0, q1, vec![standing.clone()]))
        .expect("valid");
    assert_ne!(a.points, b.points, "a standing person is kept farther from");
    let mut calm = request(q0, q1, vec![standing]);
    calm.params.obstacle_accel_m_s2 = 0.0;
    let c0 = c.correct(&calm).expect("valid");
    assert_eq!(
        a.points, c0.points,
        "at rest with no acceleration it stands like a wall"
    );
}

/// A 10 cm box level with the gripper, 0.2 m to its side, measured moving straight at it at
/// `speed_m_s`.
fn box_coming_at_the_gripper(c: &Corrector, q0: &JointVector, speed_m_s: f64) -> BoxShape {
    let eef = forward(c.model(), q0)[c.model().eef_link()]
        .translation
        .vector;
    BoxShape::new(
        "fast".into(),
        box_pose([eef.x, eef.y + 0.2, eef.z], [1.0, 0.0, 0.0, 0.0]),
        Vector3::new(0.05, 0.05, 0.05),
    )
    .moving(Vector3::new(0.0, -speed_m_s, 0.0))
}

/// Where `b` (measured at rest) is at t when it accelerates at `accel_m_s2` along `direction`
/// until it reaches `cap_m_s`, then goes on at that speed.
fn accelerating_then_capped(
    b: &BoxShape,
    direction: Vector3<f64>,
    accel_m_s2: f64,
    cap_m_s: f64,
    t_s: f64,
) -> WorldShape {
    let t_cap = cap_m_s / accel_m_s2;
    let s = if t_s < t_cap {
        0.5 * accel_m_s2 * t_s * t_s
    } else {
        0.5 * accel_m_s2 * t_cap * t_cap + cap_m_s * (t_s - t_cap)
    };
    let mut pose = b.world_from_box;
    pose.translation.vector += direction.normalize() * s;
    WorldShape::Box(BoxShape::new(b.id.clone(), pose, b.half_extents_m))
}

/// SAFE-14, the assumption the request states: a box measured at 10 m/s (inside the field's
/// range) with the default speed bound of 2 m/s contradicts it: refused, naming the velocity
/// (it was answered `ok`, every point certified while the box, moving as measured, was 9 cm
/// into the gripper at t = 0.05 s). Declaring its bound, the same box is planned under it and
/// no certified point comes within the buffer of it moving as measured or accelerating at the
/// bound in any of seven directions.
#[test]
fn a_box_measured_faster_than_its_bound_is_refused_and_planned_under_a_declared_one() {
    let c = corrector();
    let q0 = home();
    let fast = box_coming_at_the_gripper(&c, &q0, 10.0);
    let err = c
        .correct(&request(q0, q0, vec![WorldShape::Box(fast.clone())]))
        .expect_err("refused");
    assert!(
        matches!(&err, ikinqp::Error::Invalid { field, reason }
            if field == "scene.obstacles[0].velocity_m_s" && reason.contains("params.obstacle_speed_m_s")),
        "{err}"
    );
    let declared = fast.bounded(ikinqp::motion::MotionBounds {
        max_speed_m_s: Some(10.0),
        max_accel_m_s2: None,
    });
    let req = request(q0, q0, vec![WorldShape::Box(declared.clone())]);
    let accel = req.params.obstacle_accel_m_s2;
    let directions = [
        Vector3::zeros(),
        Vector3::x(),
        -Vector3::x(),
        Vector3::y(),
        -Vector3::y(),
        Vector3::z(),
        -Vector3::z(),
    ];
    for d in directions {
        let mover = Mover {
            shape: WorldShape::Box(declared.clone()),
            accel_m_s2: [d * accel, d * accel],
        };
        check_points(&c, &req, &[mover]).expect("SAFE-14");
    }
}

/// SAFE-14's second assumption, stated per obstacle: a box measured at rest that then
/// accelerates at 50 m/s² towards the gripper up to 2 m/s (so it keeps the speed bound, not
/// the default 5 m/s² one). Without saying so the corrector certifies points the box runs into
/// (that is what this motion tests); declaring `max_accel_m_s2 = 50` it certifies none.
#[test]
fn a_box_that_accelerates_harder_than_the_default_is_planned_under_its_declared_bound() {
    let c = corrector();
    let q0 = home();
    let mut q1 = q0;
    q1[0] -= 0.2;
    let resting = box_coming_at_the_gripper(&c, &q0, 0.0);
    let toward = -Vector3::y();
    let truth = |b: &BoxShape| {
        let b = b.clone();
        move |t: f64| vec![accelerating_then_capped(&b, toward, 50.0, 2.0, t)]
    };
    let undeclared = request(q0, q1, vec![WorldShape::Box(resting.clone())]);
    assert!(
        check_points_against(&c, &undeclared, &truth(&resting)).is_err(),
        "the motion breaks the default assumption: some certified point is hit"
    );
    let declared = resting.clone().bounded(ikinqp::motion::MotionBounds {
        max_speed_m_s: None,
        max_accel_m_s2: Some(50.0),
    });
    let req = request(q0, q1, vec![WorldShape::Box(declared)]);
    check_points_against(&c, &req, &truth(&resting)).expect("SAFE-14");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Obstacles that declare their own bounds (a speed of up to 3 m/s measured, an
    /// acceleration bound of up to 40 m/s², and a speed bound that holds over the plan), moving
    /// and accelerating within them: no certified point comes within the buffer of any pose
    /// they take, whatever the request's defaults say.
    #[test]
    fn certified_points_keep_the_buffer_under_each_obstacles_declared_bounds(
        dq0 in proptest::array::uniform7(-0.3f64..0.3),
        step in proptest::array::uniform7(-0.3f64..0.3),
        speed in 0.0f64..3.0,
        accel in 0.0f64..40.0,
        unit_mover in arb_mover(1.0, 1.0),
    ) {
        let c = corrector();
        let q0 = home() + JointVector::from_column_slice(&dq0);
        let scale = |s: &WorldShape| -> WorldShape {
            let bounds = ikinqp::motion::MotionBounds {
                // the fastest it gets over the plan, measured speed plus 0.5 s of acceleration
                max_speed_m_s: Some((speed + accel * 0.5).min(10.0)),
                max_accel_m_s2: Some(accel),
            };
            match s {
                WorldShape::Box(b) => WorldShape::Box(
                    b.clone().moving(b.velocity_m_s.expect("moving") * speed).bounded(bounds),
                ),
                WorldShape::Capsule { id, capsule, velocity_m_s, .. } => {
                    let [va, vb] = velocity_m_s.expect("moving");
                    WorldShape::Capsule {
                        id: id.clone(),
                        capsule: *capsule,
                        velocity_m_s: Some([va * speed, vb * speed]),
                        bounds,
                    }
                }
            }
        };
        let mover = Mover {
            shape: scale(&unit_mover.shape),
            accel_m_s2: unit_mover.accel_m_s2.map(|a| a * accel),
        };
        prop_assume!(mover.shape.speed_m_s().expect("moving") + accel * 0.5 <= 10.0);
        let shapes = vec![mover.shape.clone()];
        prop_assume!(brute_force_min_distance(&c, &q0, &shapes) >= Params::default().buffer_m);
        let (lo, hi) = (c.model().lower_rad(), c.model().upper_rad());
        prop_assume!((0..7).all(|i| q0[i] >= lo[i] && q0[i] <= hi[i]));
        let mut req = request(q0, q0 + JointVector::from_column_slice(&step), shapes);
        // defaults that would not hold these obstacles: only their own bounds may be used
        req.params.obstacle_speed_m_s = 10.0;
        req.params.obstacle_accel_m_s2 = 0.0;
        check_points(&c, &req, &[mover])?;
    }
}
