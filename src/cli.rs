//! The command implementations behind `main`: they print and return an exit code.

use crate::model::RobotModel;
use crate::runner::{run as run_scenario, RunOptions};
use crate::scenario::Scenario;
use std::path::Path;

/// Exit code of a bad-input error.
pub const EXIT_BAD_INPUT: u8 = 2;

/// `trilimb run`: returns 0 pass, 1 fail, 2 bad input.
pub fn run(path: &Path, seed: Option<u64>, progress: bool) -> u8 {
    let loaded =
        Scenario::load(path).and_then(|sc| RobotModel::load(&sc.model_path).map(|m| (sc, m)));
    let (sc, model) = match loaded {
        Ok(x) => x,
        Err(e) => {
            eprintln!("error: {e}");
            return if e.is_bad_input() { EXIT_BAD_INPUT } else { 1 };
        }
    };
    let seed_used = seed.unwrap_or(sc.seed);
    if progress {
        eprintln!(
            "trilimb {}: scenario '{}' (seed {seed_used}), {} s at dt {} s, {} Hz control",
            env!("CARGO_PKG_VERSION"),
            sc.name,
            sc.duration,
            sc.sim.dt,
            sc.sim.control_rate
        );
    }
    let r = run_scenario(
        &model,
        &sc,
        &RunOptions {
            seed,
            progress,
            stop: None,
        },
    );
    println!("{} {} (seed {})", r.verdict.status.label(), sc.name, r.seed);
    for c in &r.verdict.criteria {
        println!(
            "  [{}] {:<24} {}  (expected {})",
            if c.passed { "ok" } else { "FAIL" },
            c.name,
            c.measured,
            c.expected
        );
    }
    for (limb, pull, shear, peel) in &r.metrics.peak_cup_loads {
        println!("  cup {limb} peak load while held: pull {pull:.1} N, shear {shear:.1} N, peel {peel:.2} N·m");
    }
    println!(
        "  simulated {:.3} s in {:.2} s wall ({:.1}x real time)",
        r.metrics.sim_time,
        r.wall_time,
        r.metrics.sim_time / r.wall_time.max(1e-9)
    );
    if r.verdict.passed() {
        0
    } else {
        1
    }
}
