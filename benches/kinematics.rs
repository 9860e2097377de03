//! Forward kinematics of every link plus the validity/clearance check against 10 and
//! 1,000 known obstacles (parry BVH), per configuration; the distance routine against
//! parry's per shape pair; a motion check against the old sampled one; GA phases.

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

/// kin::distance against parry's query::distance, per shape pair, on one pose each
/// (poses near the issue's: shapes 20-60 mm apart, turned).
fn distance_pairs(c: &mut Criterion) {
    use trilimb::kin::distance::{distance, Convex};
    use trilimb::kin::shape::{shape_frame, shape_of};
    let cyl = ShapeKind::Cylinder {
        radius: 0.014,
        length: 0.1,
    };
    let cap = ShapeKind::Capsule {
        radius: 0.015,
        length: 0.06,
    };
    let bx = ShapeKind::Box {
        half: Vector3::new(0.03, 0.015, 0.02),
    };
    let ball = ShapeKind::Sphere { radius: 0.015 };
    let pa = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.0),
        UnitQuaternion::from_euler_angles(0.4, -0.3, 0.2),
    );
    let pb = Isometry3::from_parts(
        Translation3::new(0.03, 0.05, 0.06),
        UnitQuaternion::from_euler_angles(-0.2, 1.1, 0.5),
    );
    let mut g = c.benchmark_group("distance");
    for (name, a, b) in [
        ("cylinder_capsule", &cyl, &cap),
        ("cylinder_box", &cyl, &bx),
        ("box_box", &bx, &bx),
        ("box_capsule", &bx, &cap),
        ("cylinder_sphere", &cyl, &ball),
        ("capsule_capsule", &cap, &cap),
    ] {
        let (ca, cb) = (Convex::of(a), Convex::of(b));
        let (fa, fb) = (pa * shape_frame(a), pb * shape_frame(b));
        g.bench_function(format!("{name}/kin"), |bn| {
            bn.iter(|| distance(black_box(&ca), black_box(&fa), &cb, &fb))
        });
        let (sa, sb) = (shape_of(a), shape_of(b));
        let (ga, gb) = (
            trilimb::kin::convert::pose_to_glam(&fa),
            trilimb::kin::convert::pose_to_glam(&fb),
        );
        g.bench_function(format!("{name}/parry"), |bn| {
            bn.iter(|| parry3d::query::distance(black_box(&ga), sa.as_ref(), &gb, sb.as_ref()))
        });
    }
    g.finish();
}

/// A 20 deg swing of limb a's hip pitch past a ball (near: 5 mm off the knee's way; far:
/// 0.5 m away): `Checker::check_motion` (conservative advancement, 1 mm) against the old
/// check at a 1 deg joint resolution (each pose checked, the way between them not).
fn motion_check(c: &mut Criterion) {
    let sc = Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml"))
        .expect("stand.toml");
    let model = RobotModel::load(&sc.model_path).expect("model");
    let (base, q) = trilimb::kin::start_pose(&model, &sc.robot);
    let checker = Checker::new(&model);
    let j = model.limbs[0].worm[1];
    let mut qb = q.clone();
    qb[j] += 20f64.to_radians();
    let mut mid = q.clone();
    mid[j] += 10f64.to_radians();
    let knee = trilimb::kin::forward(&model, &base, &mid)
        [model.joints[model.limbs[0].worm[2]].child]
        .translation
        .vector;
    let mut g = c.benchmark_group("motion_check_20deg");
    for (name, at) in [
        ("near", knee + Vector3::new(0.0, 0.0, 0.035)),
        ("far", knee + Vector3::new(0.0, 0.0, 0.5)),
    ] {
        let env = Environment::new(
            vec![(Vector3::z(), Vector3::zeros())],
            vec![KnownObstacle {
                velocity: Vector3::zeros(),
                name: "ball".into(),
                shape: obstacle_shape(&ShapeKind::Sphere { radius: 0.015 }),
                pose: Isometry3::translation(at.x, at.y, at.z),
            }],
        );
        g.bench_function(format!("{name}/check_motion"), |b| {
            b.iter(|| checker.check_motion((&base, black_box(&q)), (&base, &qb), &env))
        });
        g.bench_function(format!("{name}/old_1deg_poses"), |b| {
            b.iter(|| {
                let n = 20;
                let mut x = q.clone();
                (0..=n).all(|i| {
                    x[j] = q[j] + (qb[j] - q[j]) * i as f64 / n as f64;
                    checker.check(&base, black_box(&x), &env).valid()
                })
            })
        });
    }
    g.finish();
}

/// One phase of the plain GA and the VSGA with reach_dynamic's ball known (the GA's inner
/// loop with the step motion check).
fn ga_phase_with_ball(c: &mut Criterion) {
    use trilimb::plan::progressive_ga::{plan_phase_with, GaParams, ReachTask, VsParams};
    let sc = Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml"))
        .expect("stand.toml");
    let model = RobotModel::load(&sc.model_path).expect("model");
    let (base, q) = trilimb::kin::start_pose(&model, &sc.robot);
    let task = ReachTask {
        limb: 0,
        target: Vector3::new(0.16, 0.03, 0.12),
        tolerance: 0.005,
        balance_margin: 0.06,
        planes: vec![(Vector3::z(), Vector3::zeros())],
        support: None,
    };
    let ball = KnownObstacle {
        velocity: Vector3::zeros(),
        name: "ball".into(),
        shape: obstacle_shape(&ShapeKind::Sphere { radius: 0.015 }),
        pose: Isometry3::translation(0.215, 0.045, 0.075),
    };
    let params = GaParams::default();
    let vs = VsParams::default();
    let mut g = c.benchmark_group("ga_phase_reach_dynamic_ball");
    for (name, v) in [("plain", None), ("vsga", Some(&vs))] {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        g.bench_function(name, |b| {
            b.iter(|| {
                plan_phase_with(
                    &model,
                    &task,
                    &params,
                    v,
                    std::slice::from_ref(&ball),
                    false,
                    &base,
                    &q,
                    0,
                    &mut rng,
                    &trilimb::plan::Termination::default(),
                )
            })
        });
    }
    g.finish();
}

criterion_group!(ga_benches, ga_phase, ga_phase_with_ball);
criterion_group!(geometry_benches, distance_pairs, motion_check);
criterion_main!(benches, ga_benches, geometry_benches);
