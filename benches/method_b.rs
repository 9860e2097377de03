//! Method B: one first-grade search for climb_wall's move (the default budget, 100
//! generations, and Steps 1-6 as printed with `fill_new_popu`: 4 x 20 + 50), and one
//! virtual-compliance tick (bar loads, fuzzy inference, joint corrections) with a
//! ball 15 mm from the thigh, with the bundled rule file and with its other choices of
//! eq. 14's resultant and of the defuzzification.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use std::path::Path;
use trilimb::kin;
use trilimb::kin::check::{Checker, Environment, KnownObstacle};
use trilimb::model::RobotModel;
use trilimb::plan::compliance::{Compliance, RuleBase};
use trilimb::plan::two_grade::{first_grade, MoveProblem};
use trilimb::scenario::Scenario;
use trilimb::sim::Sim;

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let sc = Scenario::load(&root.join("worlds/climb_wall.toml")).unwrap();
    let model = RobotModel::load(&sc.model_path).unwrap();
    let (base, q) = trilimb::kin::start_pose(&model, &sc.robot);
    let sim = Sim::new(&model, &sc);
    let env = Environment::new(
        sim.surfaces().iter().map(|s| (s.normal, s.point)).collect(),
        vec![],
    );
    let checker = Checker::new(&model);
    let mv = &sc.task.climb.as_ref().unwrap().moves[0];
    let mp = MoveProblem::standing(
        &model,
        &checker,
        &env,
        base,
        q.clone(),
        model.limb_id(&mv.limb).unwrap(),
        Vector3::from(mv.target),
        -Vector3::x(),
    );
    let p = trilimb::plan::config::PlannerConfig::of(&sc)
        .unwrap()
        .two_grade;
    let mut g = c.benchmark_group("method_b");
    g.sample_size(20);
    let mut seed = 0u64;
    g.bench_function("first_grade", |b| {
        b.iter(|| {
            seed += 1;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            black_box(first_grade(&mp, &p, &mut rng).ranked.len())
        })
    });
    // Steps 1-6 as printed (`fill_new_popu`), with the budget the README measures it on:
    // four inner runs of at most 20 generations, then 50 of the final GA.
    let fill = trilimb::plan::two_grade::TwoGradeParams {
        fill_new_popu: true,
        inner_generations: 20,
        final_generations: 50,
        precision_balance: 0.05,
        ..p
    };
    g.bench_function("first_grade_steps_1_6", |b| {
        b.iter(|| {
            seed += 1;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            black_box(first_grade(&mp, &fill, &mut rng).ranked.len())
        })
    });
    g.finish();

    let rules = RuleBase::load(&root.join("models/compliance.toml")).unwrap();
    let comp = Compliance::new(&model, rules, 0);
    let mut qa = q;
    let a = &model.limbs[0];
    qa[a.worm[1]] = 50f64.to_radians();
    qa[a.worm[2]] = -70f64.to_radians();
    let body = Isometry3::translation(0.0, 0.0, 0.09);
    let poses = kin::forward(&model, &body, &qa);
    let at = poses[model.link_id("a_thigh").unwrap()] * Point3::new(0.05, 0.0, 0.045);
    let obstacles = [KnownObstacle {
        velocity: nalgebra::Vector3::zeros(),
        name: "ball".into(),
        shape: parry3d::shape::SharedShape::ball(0.02),
        pose: Isometry3::from_parts(Translation3::from(at.coords), UnitQuaternion::identity()),
    }];
    c.bench_function("compliance_tick", |b| {
        b.iter(|| black_box(comp.tick(&model, black_box(&poses), &obstacles).dq))
    });
    // The same tick with the other choices of the rule file (eq. 14, defuzzification).
    let text = std::fs::read_to_string(root.join("models/compliance.toml")).unwrap();
    for (resultant, defuzzify) in [
        ("sum", "weighted"),
        ("vector", "centroid"),
        ("vector", "weighted"),
    ] {
        let variant: String = text
            .lines()
            .map(|l| {
                if l.starts_with("resultant =") {
                    format!("resultant = \"{resultant}\"")
                } else if l.starts_with("defuzzify =") {
                    format!("defuzzify = \"{defuzzify}\"")
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        let rules = RuleBase::parse(Path::new("variant.toml"), &variant).unwrap();
        let comp = Compliance::new(&model, rules, 0);
        c.bench_function(&format!("compliance_tick_{resultant}_{defuzzify}"), |b| {
            b.iter(|| black_box(comp.tick(&model, black_box(&poses), &obstacles).dq))
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
