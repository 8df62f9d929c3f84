//! One full correction (10 QP steps + exact verification of every point), three workloads:
//! free space (no obstacle near the arm), contact-rich (a slab within a few cm of several links
//! for most steps, the proposal pushing into it), and 60 contact-rich scenes (a box beside each
//! of links 2–7 in ten directions, the proposal pushing into it). Targets on the 2-core dev
//! machine: p50 ≤ 0.1 ms free space; contact-rich p50 ≤ 150 µs, p99 ≤ 500 µs.
//! Run: `cargo bench -p ikinqp`.

use criterion::{Criterion, criterion_group, criterion_main};
use ikinqp::Proposal;
use ikinqp::geometry::{self, BoxShape, WorldShape};
use ikinqp::kinematics::forward;
use ikinqp::model::box_pose;
use ikinqp::{Corrector, Params, Request};
use nalgebra::Vector3;
use std::hint::black_box;

/// The shipped arms have 7 joints.
type JointVector = ikinqp::JointVector<7>;
type RobotModel = ikinqp::RobotModel<7>;

pub fn free_space(c: &Corrector) -> Request {
    let q0 = c.model().home;
    let mut q1 = q0;
    q1[0] -= 0.15;
    q1[3] += 0.05;
    Request {
        q0,
        qd0: JointVector::zeros(),
        proposal: Proposal::Joints(q1),
        q_last_safe: None,
        obstacles: vec![].into(),
        params: Params::default(),
    }
}

/// The box `at(s)` moved in (s falling from `from_m` in 3 mm steps) until it is 3 cm from the
/// arm at `q0`; None if it is never that close or already closer at the start.
fn moved_in(
    c: &Corrector,
    q0: &JointVector,
    from_m: f64,
    at: impl Fn(f64) -> BoxShape,
) -> Option<BoxShape> {
    let shapes = c.world_shapes(&forward(c.model(), q0));
    let gap = |b: &BoxShape| {
        shapes
            .iter()
            .filter_map(|s| geometry::capsule_box(s, b, 1.0))
            .map(|p| p.distance_m)
            .fold(f64::INFINITY, f64::min)
    };
    if gap(&at(from_m)) < 0.03 {
        return None;
    }
    (0..100)
        .map(|i| at(from_m - 0.003 * i as f64))
        .find(|b| gap(b) < 0.03)
}

pub fn contact_rich(c: &Corrector) -> Request {
    let q0 = c.model().home;
    let frames = forward(c.model(), &q0);
    let eef = frames[c.model().eef_link()].translation.vector;
    let wrist = frames[5].translation.vector;
    // a slab beside the gripper, wrist and forearm, on the side joint 1 turns towards, moved in
    // until it is 3 cm from the arm
    let slab = moved_in(c, &q0, 0.3, |dy| {
        let center = [0.5 * (eef.x + wrist.x), eef.y + dy, 0.5 * (eef.z + wrist.z)];
        BoxShape::new(
            "slab".into(),
            box_pose(center, [1.0, 0.0, 0.0, 0.0]),
            Vector3::new(0.2, 0.02, 0.25),
        )
    })
    .expect("the slab reaches the arm");
    let mut q1 = q0;
    q1[0] -= 0.2;
    Request {
        q0,
        qd0: JointVector::zeros(),
        proposal: Proposal::Joints(q1),
        q_last_safe: None,
        obstacles: vec![WorldShape::Box(slab)].into(),
        params: Params::default(),
    }
}

/// Sixty scenes: a 10 cm cube moved in from the origin of each of links 2–7 along ten
/// directions spread over the sphere (a Fibonacci lattice) until it is 3 cm from the arm, the
/// proposal a 0.2 rad step of every joint before the link, each the way that brings the link's
/// origin closer. Kept: the scenes where the correction needs the solver at least once.
pub fn contact_rich_scenes(c: &Corrector) -> Vec<Request> {
    let q0 = c.model().home;
    let frames = forward(c.model(), &q0);
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut out = Vec::new();
    for (link, frame) in frames.iter().enumerate().take(8).skip(2) {
        let origin = frame.translation.vector;
        for k in 0..10 {
            let z = 1.0 - 2.0 * (k as f64 + 0.5) / 10.0;
            let r = (1.0 - z * z).sqrt();
            let dir = Vector3::new(
                r * (golden * k as f64).cos(),
                r * (golden * k as f64).sin(),
                z,
            );
            let Some(cube) = moved_in(c, &q0, 0.5, |s| {
                BoxShape::new(
                    "cube".into(),
                    box_pose((origin + dir * s).into(), [1.0, 0.0, 0.0, 0.0]),
                    Vector3::new(0.05, 0.05, 0.05),
                )
            }) else {
                continue;
            };
            // each joint steps the way that moves the link's origin towards the cube
            let mut q1 = q0;
            for j in 0..link.min(7) {
                let mut dq = q0;
                dq[j] += 1e-4;
                let moved = forward(c.model(), &dq)[link].translation.vector - origin;
                q1[j] += 0.2f64.copysign(moved.dot(&dir));
            }
            let req = Request {
                q0,
                qd0: JointVector::zeros(),
                proposal: Proposal::Joints(q1),
                q_last_safe: None,
                obstacles: vec![WorldShape::Box(cube)].into(),
                params: Params::default(),
            };
            if corrector_needs_solver(c, &req) {
                out.push(req);
            }
        }
    }
    out
}

fn corrector_needs_solver(c: &Corrector, req: &Request) -> bool {
    c.correct(req)
        .is_ok_and(|out| out.status != ikinqp::Status::Failsafe && out.solver_steps > 0)
}

/// p50 and p99 of single corrections (the targets are stated as percentiles), cycling through
/// `reqs`.
fn percentiles_us(corrector: &Corrector, reqs: &[Request], n: usize) -> (f64, f64) {
    let mut us: Vec<f64> = (0..n)
        .map(|i| {
            let req = &reqs[i % reqs.len()];
            let t0 = std::time::Instant::now();
            black_box(corrector.correct(black_box(req)).ok());
            t0.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    us.sort_by(f64::total_cmp);
    (us[n / 2], us[n * 99 / 100])
}

fn bench(c: &mut Criterion) {
    let corrector = Corrector::new(RobotModel::shipped().expect("model")).expect("corrector");
    let free = free_space(&corrector);
    let rich = contact_rich(&corrector);
    let out = corrector.correct(&rich).expect("contact-rich solves");
    eprintln!(
        "contact-rich: status {:?}, {} points, corrected steps {}, solver steps {}, min distance {:.4} m",
        out.status,
        out.points.len(),
        out.corrected_steps,
        out.solver_steps,
        out.min_distance_m
    );
    let scenes = contact_rich_scenes(&corrector);
    let outs: Vec<_> = scenes
        .iter()
        .map(|r| corrector.correct(r).expect("a scene solves"))
        .collect();
    let solver_steps: u32 = outs.iter().map(|o| o.solver_steps).sum();
    let closest = outs
        .iter()
        .map(|o| o.min_distance_m)
        .fold(f64::INFINITY, f64::min);
    eprintln!(
        "contact-rich scenes: {} of 60 kept, {solver_steps} solver steps, closest {closest:.4} m",
        scenes.len()
    );
    for (name, reqs) in [
        ("free_space", std::slice::from_ref(&free)),
        ("contact_rich", std::slice::from_ref(&rich)),
        ("contact_rich_scenes", &scenes[..]),
    ] {
        let (p50, p99) = percentiles_us(&corrector, reqs, 3000);
        eprintln!("{name}: p50 {p50:.1} us, p99 {p99:.1} us over 3000 corrections");
    }
    c.bench_function("correction/free_space", |b| {
        b.iter(|| corrector.correct(black_box(&free)))
    });
    c.bench_function("correction/contact_rich", |b| {
        b.iter(|| corrector.correct(black_box(&rich)))
    });
    c.bench_function("correction/contact_rich_scenes", |b| {
        b.iter(|| {
            for req in &scenes {
                black_box(corrector.correct(black_box(req)).ok());
            }
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
