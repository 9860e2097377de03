//! The planning clock's cost table (`kin::work::WorkCosts::CALIBRATED`): one benchmark per
//! counted operation, on the robot at its stand pose. Each counted cost excludes what is
//! counted apart (a validity check's distance queries are counted as distances, so the
//! check is measured with no obstacle known).
//!
//! `cargo bench --bench work`; the medians, and the model checked against measured search
//! times, are in `docs/results/2026-12-22-planning-clock.md`.

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::{Isometry3, Vector3};
use std::path::Path;
use trilimb::kin::check::{obstacle_shape, Checker, Environment, KnownObstacle};
use trilimb::model::{RobotModel, ShapeKind};
use trilimb::plan::compliance::RuleBase;
use trilimb::scenario::Scenario;

/// This thread's CPU time (ns), not the wall clock: on a shared, loaded machine a thread
/// waiting for a core is not charged, so the table does not depend on the load.
struct ThreadCpu;

impl Measurement for ThreadCpu {
    type Intermediate = f64;
    type Value = f64;
    fn start(&self) -> f64 {
        trilimb::kin::work::thread_cpu()
    }
    fn end(&self, t0: f64) -> f64 {
        (trilimb::kin::work::thread_cpu() - t0) * 1e9
    }
    fn add(&self, a: &f64, b: &f64) -> f64 {
        a + b
    }
    fn zero(&self) -> f64 {
        0.0
    }
    fn to_f64(&self, v: &f64) -> f64 {
        *v
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &CpuNanos
    }
}

struct CpuNanos;

impl ValueFormatter for CpuNanos {
    fn scale_values(&self, _typical: f64, values: &mut [f64]) -> &'static str {
        values.iter_mut().for_each(|v| *v *= 1e-3);
        "µs (thread CPU)"
    }
    fn scale_throughputs(&self, _: f64, _: &Throughput, _: &mut [f64]) -> &'static str {
        "-"
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

fn costs(c: &mut Criterion<ThreadCpu>) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let sc = Scenario::load(&root.join("worlds/stand.toml")).expect("stand.toml");
    let model = RobotModel::load(&sc.model_path).expect("model");
    let (base, q) = trilimb::kin::start_pose(&model, &sc.robot);
    let checker = Checker::new(&model);
    let floor = vec![(Vector3::z(), Vector3::zeros())];
    let bare = Environment::new(floor.clone(), Vec::new());
    let poses = trilimb::kin::forward(&model, &base, &q);
    let limb = &model.limbs[0];
    let ankle = poses[limb.cup_link].translation.vector;
    let local = base.inverse_transform_point(&ankle.into()).coords;
    let seed = limb.worm.map(|j| q[j]);
    let ball = KnownObstacle {
        name: "ball".into(),
        shape: obstacle_shape(&ShapeKind::Sphere { radius: 0.02 }),
        pose: Isometry3::translation(0.2, 0.0, 0.2),
        velocity: Vector3::zeros(),
    };
    let one = Environment::new(floor, vec![ball]);
    let rules = RuleBase::load(&root.join("models/compliance.toml")).expect("rules");

    let mut g = c.benchmark_group("work");
    g.bench_function("forward", |b| {
        b.iter(|| trilimb::kin::forward(&model, black_box(&base), black_box(&q)))
    });
    g.bench_function("ik", |b| {
        b.iter(|| trilimb::kin::leg_ik(&model, 0, black_box(&local), &seed))
    });
    g.bench_function("check", |b| {
        b.iter(|| checker.check_poses(black_box(&poses), black_box(&q), &bare))
    });
    // One obstacle: the check plus one distance query per collision shape of the robot.
    g.bench_function("check_one_obstacle", |b| {
        b.iter(|| checker.check_poses(black_box(&poses), black_box(&q), &one))
    });
    g.bench_function("inference", |b| {
        b.iter(|| rules.infer(black_box([0.02, 0.005, 0.0])))
    });
    g.finish();
    let before = trilimb::kin::work::snapshot();
    black_box(checker.check_poses(&poses, &q, &one));
    let w = trilimb::kin::work::snapshot().since(before);
    println!(
        "distance queries in one check_one_obstacle: {} (the distance cost is the difference \
         of the two check medians over this count)",
        w.distances
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().with_measurement(ThreadCpu);
    targets = costs
}
criterion_main!(benches);
