//! Physics speed of the stand scene: one physics step, and the whole `stand.toml` run
//! (its real-time factor is 10.5 s divided by the measured time).

use criterion::{criterion_group, criterion_main, Criterion};
use std::path::Path;
use trilimb::model::RobotModel;
use trilimb::runner::{run, RunOptions};
use trilimb::scenario::Scenario;
use trilimb::sim::Sim;

fn load() -> (RobotModel, Scenario) {
    let sc = Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml"))
        .expect("stand.toml");
    let model = RobotModel::load(&sc.model_path).expect("model");
    (model, sc)
}

fn physics_step(c: &mut Criterion) {
    let (model, sc) = load();
    let mut sim = Sim::new(&model, &sc);
    c.bench_function("stand_physics_step", |b| b.iter(|| sim.step(&model)));
}

fn stand_run(c: &mut Criterion) {
    let (model, sc) = load();
    let mut g = c.benchmark_group("stand_run");
    g.sample_size(10);
    g.bench_function("stand_toml_10_5s", |b| {
        b.iter(|| run(&model, &sc, &RunOptions::default()))
    });
    g.finish();
}

criterion_group!(benches, physics_step, stand_run);
criterion_main!(benches);
