//! The planning clock's cost model checked against measured CPU time: runs scenarios under
//! `[planning] clock = "measured"` (every planner call's thread CPU time is recorded beside
//! its counted work) and compares, per kind of call, the modelled time (counted work at
//! `WorkCosts::CALIBRATED`) with the measured one.
//!
//! `cargo run --release --example planning_clock -- worlds/climb_wall_sudden_obstacle.toml
//! worlds/reach_dynamic.toml ...`

use std::path::Path;
use trilimb::kin::work::WorkCosts;
use trilimb::model::RobotModel;
use trilimb::plan::CallKind;
use trilimb::run::{run, RunOptions};
use trilimb::scenario::{PlanningClock, Scenario};

fn main() {
    let files: Vec<String> = std::env::args().skip(1).collect();
    println!(
        "{:<36} {:<6} {:>6} {:>12} {:>12} {:>7} {:>14}",
        "scenario", "call", "calls", "modelled ms", "measured ms", "ratio", "largest ms"
    );
    let seed: u64 = std::env::var("SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    for arg in &files {
        // FILE or FILE:PLANNER
        let (f, planner) = match arg.rsplit_once(':') {
            Some((f, p)) => (f, Some(p)),
            None => (arg.as_str(), None),
        };
        let mut sc = Scenario::load(Path::new(f)).expect("scenario");
        if let Some(p) = planner {
            sc.task.planner = p.to_string();
        }
        let model = RobotModel::load(&sc.model_path).expect("model");
        sc.planning.clock = PlanningClock::Measured;
        sc.planning.cpu_factor = 1.0;
        let opts = RunOptions {
            seed: Some(seed),
            ..RunOptions::default()
        };
        let r = run(&model, &sc, &opts);
        if let Some(dump) = std::env::var_os("DUMP") {
            use std::io::Write;
            let mut f = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(dump)
                .expect("dump file");
            for c in &r.planning_calls {
                let _ = writeln!(
                    f,
                    "{}",
                    serde_json::json!({"scenario": sc.name, "planner": sc.task.planner, "seed": seed, "call": c})
                );
            }
        }
        for kind in [CallKind::Solve, CallKind::Next, CallKind::Swing] {
            let calls: Vec<_> = r.planning_calls.iter().filter(|c| c.kind == kind).collect();
            if calls.is_empty() {
                continue;
            }
            let modelled: f64 = calls
                .iter()
                .map(|c| WorkCosts::CALIBRATED.seconds(&c.work))
                .sum();
            let measured: f64 = calls.iter().map(|c| c.cpu).sum();
            let largest = calls.iter().map(|c| c.cpu).fold(0.0, f64::max);
            let n = calls.len() as f64;
            let mean = |f: &dyn Fn(&trilimb::kin::work::Work) -> u64| {
                calls.iter().map(|c| f(&c.work) as f64).sum::<f64>() / n
            };
            if std::env::var_os("WORK").is_some() {
                println!(
                    "  per call: forward {:.1}, ik {:.1}, checks {:.1}, distances {:.1}, \
                     projections {:.1}, inferences {:.1}, evaluations {:.1}",
                    mean(&|w| w.forward),
                    mean(&|w| w.ik),
                    mean(&|w| w.checks),
                    mean(&|w| w.distances),
                    mean(&|w| w.projections),
                    mean(&|w| w.inferences),
                    mean(&|w| w.evaluations)
                );
            }
            println!(
                "{:<36} {:<6} {:>6} {:>12.2} {:>12.2} {:>7.2} {:>14.2}",
                format!("{}:{}", sc.name, sc.task.planner),
                format!("{kind:?}").to_lowercase(),
                calls.len(),
                modelled * 1e3,
                measured * 1e3,
                modelled / measured.max(1e-12),
                largest * 1e3
            );
        }
    }
}
