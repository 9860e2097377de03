//! Physics speed of the stand scene: one physics step for each way of articulating the
//! robot (same run, so the variants compare on the same machine load), and the whole
//! `stand.toml` run (its real-time factor is 10.5 s divided by the measured time).

use criterion::{criterion_group, criterion_main, Criterion};
use std::path::Path;
use trilimb::model::RobotModel;
use trilimb::record::Recorder;
use trilimb::run::{run, run_observed, RunOptions};
use trilimb::scenario::{Articulation, Scenario};
use trilimb::sim::Sim;

fn load() -> (RobotModel, Scenario) {
    let sc = Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml"))
        .expect("stand.toml");
    let model = RobotModel::load(&sc.model_path).expect("model");
    (model, sc)
}

fn physics_step(c: &mut Criterion) {
    let (model, sc) = load();
    let mut g = c.benchmark_group("stand_physics_step");
    for (name, art, iters) in [
        ("multibody_it1", Articulation::Multibody, 1),
        ("hybrid_it1", Articulation::Hybrid, 1),
        ("impulse_it1", Articulation::Impulse, 1),
        ("impulse_it4", Articulation::Impulse, 4),
    ] {
        let mut sc = sc.clone();
        sc.sim.articulation = art;
        sc.sim.solver_iterations = iters;
        let mut sim = Sim::new(&model, &sc);
        g.bench_function(name, |b| b.iter(|| sim.step(&model)));
    }
    g.finish();
}

fn stand_run(c: &mut Criterion) {
    let (model, sc) = load();
    let mut g = c.benchmark_group("stand_run");
    g.sample_size(10);
    g.bench_function("stand_toml_10_5s", |b| {
        b.iter(|| run(&model, &sc, &RunOptions::default()))
    });
    // The same run recorded to MCAP: the difference is the cost of recording.
    let path = std::env::temp_dir().join(format!("trilimb-bench-{}.mcap", std::process::id()));
    g.bench_function("stand_toml_10_5s_recorded", |b| {
        b.iter(|| {
            let mut rec = Recorder::create(&path, "bench".into()).expect("temp file");
            let r = run_observed(&model, &sc, &RunOptions::default(), &mut rec);
            rec.close().expect("recording closes");
            r
        })
    });
    let _ = std::fs::remove_file(&path);
    g.finish();
}

criterion_group!(benches, physics_step, stand_run);
criterion_main!(benches);
