//! Forward kinematics of every link plus the validity/clearance check against 10 and
//! 1,000 known obstacles (parry BVH), per configuration.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use std::path::Path;
use trilimb::kin::check::{obstacle_shape, Checker, Environment, KnownObstacle};
use trilimb::model::{RobotModel, ShapeKind};
use trilimb::scenario::Scenario;

fn env(n: usize) -> Environment {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let obstacles = (0..n)
        .map(|i| {
            let at = Vector3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(0.3..2.0),
            );
            let kind = if i % 2 == 0 {
                ShapeKind::Sphere {
                    radius: rng.random_range(0.01..0.05),
                }
            } else {
                ShapeKind::Box {
                    half: Vector3::new(0.03, 0.02, 0.04),
                }
            };
            KnownObstacle {
                velocity: nalgebra::Vector3::zeros(),
                name: format!("o{i}"),
                shape: obstacle_shape(&kind),
                pose: Isometry3::from_parts(
                    Translation3::from(at),
                    UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
                ),
            }
        })
        .collect();
    Environment::new(vec![(Vector3::z(), Vector3::zeros())], obstacles)
}

fn fk_and_clearance(c: &mut Criterion) {
    let sc = Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml"))
        .expect("stand.toml");
    let model = RobotModel::load(&sc.model_path).expect("model");
    let (base, q) = trilimb::kin::start_pose(&model, &sc.robot);
    let checker = Checker::new(&model);
    let mut g = c.benchmark_group("fk_and_check");
    for n in [10, 1000] {
        let e = env(n);
        g.bench_function(format!("{n}_obstacles"), |b| {
            b.iter(|| checker.check(black_box(&base), black_box(&q), &e))
        });
    }
    g.bench_function("fk_only", |b| {
        b.iter(|| trilimb::kin::forward(&model, black_box(&base), black_box(&q)))
    });
    g.finish();
}

criterion_group!(benches, fk_and_clearance);

fn ga_phase(c: &mut Criterion) {
    use trilimb::plan::progressive_ga::{plan_phase, GaParams, ReachTask};
    let sc = Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml"))
        .expect("stand.toml");
    let model = RobotModel::load(&sc.model_path).expect("model");
    let (base, q) = trilimb::kin::start_pose(&model, &sc.robot);
    let task = ReachTask {
        limb: 0,
        target: Vector3::new(0.17, 0.03, 0.12),
        tolerance: 0.005,
        balance_margin: 0.06,
        planes: vec![(Vector3::z(), Vector3::zeros())],
        support: None,
    };
    let params = GaParams::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    c.bench_function("progressive_ga_phase_pop50_gen30_m10", |b| {
        b.iter(|| plan_phase(&model, &task, &params, &base, &q, 0, &mut rng))
    });
}

criterion_group!(ga_benches, ga_phase);
criterion_main!(benches, ga_benches);
