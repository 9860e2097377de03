//! Physics speed (issue #19), each benchmark a throughput in physics steps, so criterion
//! prints steps per second beside the time (`tools/bench_medians.py` prints the medians):
//!
//! - `stand_physics_step`: one `Sim::step` of the stand scene for each way of
//!   articulating the robot (`cup_rooted_it1`: issue 27) and each way of keeping the
//!   joint-limit rows, in one run so the variants compare under the same machine load;
//! - `runs`: whole runs through the real code path (`run::run`: planner, executor,
//!   perception, physics) of `worlds/stand.toml` (10.5 s simulated) and of the main job
//!   `worlds/climb_wall_sudden_obstacle.toml`, without recording, each also under the
//!   cup-rooted articulation, and the stand recorded to MCAP (the difference is the
//!   recorder's cost).
//!
//! `cargo bench --bench physics`; a change compares against a saved run with
//! `-- --save-baseline before` then `-- --baseline before` (README, "Speed").

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::path::Path;
use trilimb::model::RobotModel;
use trilimb::record::Recorder;
use trilimb::run::{run, run_observed, RunOptions};
use trilimb::scenario::{Articulation, Scenario};
use trilimb::sim::{LimitRows, Sim};

fn load(world: &str) -> (RobotModel, Scenario) {
    let sc = Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("worlds")
            .join(world),
    )
    .expect("scenario");
    let model = RobotModel::load(&sc.model_path).expect("model");
    (model, sc)
}

fn physics_step(c: &mut Criterion) {
    let (model, sc) = load("stand.toml");
    let mut g = c.benchmark_group("stand_physics_step");
    g.throughput(Throughput::Elements(1));
    for (name, art, iters, rows) in [
        (
            "multibody_it1",
            Articulation::Multibody,
            1,
            LimitRows::NearStop,
        ),
        (
            "multibody_it1_limit_rows_always",
            Articulation::Multibody,
            1,
            LimitRows::Always,
        ),
        ("hybrid_it1", Articulation::Hybrid, 1, LimitRows::NearStop),
        ("per_leg_it1", Articulation::PerLeg, 1, LimitRows::NearStop),
        (
            "cup_rooted_it1",
            Articulation::CupRooted,
            1,
            LimitRows::NearStop,
        ),
        ("impulse_it1", Articulation::Impulse, 1, LimitRows::NearStop),
        ("impulse_it4", Articulation::Impulse, 4, LimitRows::NearStop),
    ] {
        let mut sc = sc.clone();
        sc.sim.articulation = art;
        sc.sim.solver_iterations = iters;
        let mut sim = Sim::new(&model, &sc);
        sim.set_limit_rows(&model, rows);
        g.bench_function(name, |b| b.iter(|| sim.step(&model)));
    }
    g.finish();
}

/// Physics steps of a whole run of `sc` (one run, to size the throughput).
fn run_steps(model: &RobotModel, sc: &Scenario) -> u64 {
    let r = run(model, sc, &RunOptions::default());
    (r.metrics.sim_time / sc.sim.dt).round() as u64
}

fn runs(c: &mut Criterion) {
    let mut g = c.benchmark_group("runs");
    g.sample_size(10);
    for (name, world, art) in [
        ("stand", "stand.toml", None),
        (
            "stand_cup_rooted",
            "stand.toml",
            Some(Articulation::CupRooted),
        ),
        (
            "climb_wall_sudden_obstacle",
            "climb_wall_sudden_obstacle.toml",
            None,
        ),
        (
            "climb_wall_sudden_obstacle_cup_rooted",
            "climb_wall_sudden_obstacle.toml",
            Some(Articulation::CupRooted),
        ),
    ] {
        let (model, mut sc) = load(world);
        if let Some(a) = art {
            sc.sim.articulation = a;
        }
        g.throughput(Throughput::Elements(run_steps(&model, &sc)));
        g.bench_function(name, |b| {
            b.iter(|| run(&model, &sc, &RunOptions::default()))
        });
    }
    // The stand recorded to MCAP: the difference from `stand` is the cost of recording.
    let (model, sc) = load("stand.toml");
    g.throughput(Throughput::Elements(run_steps(&model, &sc)));
    let path = std::env::temp_dir().join(format!("trilimb-bench-{}.mcap", std::process::id()));
    g.bench_function("stand_recorded", |b| {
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

criterion_group!(benches, physics_step, runs);
criterion_main!(benches);
