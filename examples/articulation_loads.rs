//! Runs bundled scenarios under two articulations and prints each cup's peak pull, shear
//! and peel, the verdict, the body drift and the wall time (issue 27: loads read from the
//! cup-rooted articulation's root wrench against the one multibody's joint reading).
//!
//! `cargo run --release --example articulation_loads -- [SCENARIO...]` (default: every
//! `worlds/*.toml`); `ARTICULATIONS=multibody,cup_rooted` picks the two.

use std::path::Path;
use trilimb::model::RobotModel;
use trilimb::run::{run, RunOptions};
use trilimb::scenario::{Articulation, Scenario};

fn articulation(name: &str) -> Articulation {
    match name {
        "multibody" => Articulation::Multibody,
        "cup_rooted" => Articulation::CupRooted,
        "per_leg" => Articulation::PerLeg,
        "hybrid" => Articulation::Hybrid,
        "impulse" => Articulation::Impulse,
        other => panic!("unknown articulation {other}"),
    }
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut names: Vec<String> = std::env::args().skip(1).collect();
    if names.is_empty() {
        let mut all: Vec<_> = std::fs::read_dir(root.join("worlds"))
            .expect("worlds/")
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
            .collect();
        all.sort();
        names = all;
    }
    let arts: Vec<Articulation> = std::env::var("ARTICULATIONS")
        .unwrap_or_else(|_| "multibody,cup_rooted".into())
        .split(',')
        .map(articulation)
        .collect();
    println!(
        "scenario\tarticulation\tverdict\twall_s\tsim_s\tlimb\tpull_N\tshear_N\tpeel_Nm\tlost"
    );
    for name in &names {
        let sc =
            Scenario::load(&root.join("worlds").join(format!("{name}.toml"))).expect("scenario");
        let model = RobotModel::load(&sc.model_path).expect("model");
        for &a in &arts {
            let mut sc = sc.clone();
            sc.sim.articulation = a;
            let t = std::time::Instant::now();
            let r = run(&model, &sc, &RunOptions::default());
            let wall = t.elapsed().as_secs_f64();
            let lost: Vec<String> = r
                .metrics
                .cups_lost
                .iter()
                .map(|l| format!("{}@{:.3}", l.0, l.3))
                .collect();
            for (limb, pull, shear, peel) in &r.metrics.peak_cup_loads {
                println!(
                    "{name}\t{}\t{:?}\t{wall:.2}\t{:.2}\t{limb}\t{pull:.3}\t{shear:.3}\t{peel:.4}\t{}",
                    a.name(),
                    r.verdict.status,
                    r.metrics.sim_time,
                    lost.join(",")
                );
            }
        }
    }
}
