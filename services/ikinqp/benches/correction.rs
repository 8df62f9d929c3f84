//! One full correction (10 QP steps + exact verification of every point), two workloads:
//! free space (no obstacle near the arm) and contact-rich (a box within a few cm of several
//! links for most steps, the proposal pushing into it). Targets on the 2-core dev machine:
//! p50 ≤ 0.1 ms free space, ≤ 1 ms contact-rich. Run: `cargo bench -p ikinqp`.

use criterion::{Criterion, criterion_group, criterion_main};
use ikinqp::geometry::{self, BoxShape};
use ikinqp::kinematics::forward;
use ikinqp::model::box_pose;
use ikinqp::{Corrector, JointVector, Params, Request, RobotModel};
use nalgebra::Vector3;
use std::hint::black_box;

pub fn free_space(c: &Corrector) -> Request {
    let q0 = c.model().home;
    let mut q1 = q0;
    q1[0] -= 0.15;
    q1[3] += 0.05;
    Request {
        q0,
        qd0: JointVector::zeros(),
        q1,
        q_last_safe: None,
        obstacles: vec![],
        params: Params::default(),
    }
}

pub fn contact_rich(c: &Corrector) -> Request {
    let q0 = c.model().home;
    let frames = forward(c.model(), &q0);
    let eef = frames[c.model().eef_link()].translation.vector;
    let wrist = frames[5].translation.vector;
    // a slab beside the gripper, wrist and forearm, on the side joint 1 turns towards, moved in
    // until it is 3 cm from the arm
    let slab_at = |dy: f64| {
        let center = [0.5 * (eef.x + wrist.x), eef.y + dy, 0.5 * (eef.z + wrist.z)];
        BoxShape::new(
            "slab".into(),
            box_pose(center, [1.0, 0.0, 0.0, 0.0]),
            Vector3::new(0.2, 0.02, 0.25),
        )
    };
    let shapes = c.world_shapes(&frames);
    let gap = |slab: &BoxShape| {
        shapes
            .iter()
            .filter_map(|s| geometry::capsule_box(s, slab, 1.0))
            .map(|p| p.distance_m)
            .fold(f64::INFINITY, f64::min)
    };
    let dy = (0..100)
        .map(|i| 0.3 - 0.003 * i as f64)
        .find(|&dy| gap(&slab_at(dy)) < 0.03)
        .expect("the slab reaches the arm");
    let mut q1 = q0;
    q1[0] -= 0.2;
    Request {
        q0,
        qd0: JointVector::zeros(),
        q1,
        q_last_safe: None,
        obstacles: vec![slab_at(dy)],
        params: Params::default(),
    }
}

/// p50 and p99 of single corrections (the targets are stated as percentiles).
fn percentiles_us(corrector: &Corrector, req: &Request, n: usize) -> (f64, f64) {
    let mut us: Vec<f64> = (0..n)
        .map(|_| {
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
    for (name, req) in [("free_space", &free), ("contact_rich", &rich)] {
        let (p50, p99) = percentiles_us(&corrector, req, 3000);
        eprintln!("{name}: p50 {p50:.1} us, p99 {p99:.1} us over 3000 corrections");
    }
    c.bench_function("correction/free_space", |b| {
        b.iter(|| corrector.correct(black_box(&free)))
    });
    c.bench_function("correction/contact_rich", |b| {
        b.iter(|| corrector.correct(black_box(&rich)))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
