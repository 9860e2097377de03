//! The command implementations behind `main`: they print and return an exit code.

use crate::model::RobotModel;
use crate::record::{inspect::inspect as inspect_log, Recorder};
use crate::runner::{run_observed, NoObserver, RunObserver, RunOptions};
use crate::scenario::Scenario;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// Exit code of a bad-input error.
pub const EXIT_BAD_INPUT: u8 = 2;

/// Where a recording goes by default: `logs/<scenario>-s<seed>.mcap`.
pub fn default_log_path(scenario: &str, seed: u64) -> PathBuf {
    PathBuf::from("logs").join(format!("{scenario}-s{seed}.mcap"))
}

/// The process-wide stop flag, raised by SIGINT or SIGTERM.
pub fn stop_flag() -> Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        // If a handler cannot be installed the run still works; it just cannot be stopped
        // gracefully.
        let _ = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst));
        flag
    })
    .clone()
}

/// Options of `trilimb run`.
pub struct RunArgs {
    pub scenario: PathBuf,
    pub seed: Option<u64>,
    pub progress: bool,
    pub out: Option<PathBuf>,
    pub record: bool,
    pub command_line: String,
}

/// `trilimb run`: returns 0 pass, 1 fail, 2 bad input.
pub fn run(args: &RunArgs) -> u8 {
    let loaded = Scenario::load(&args.scenario)
        .and_then(|sc| RobotModel::load(&sc.model_path).map(|m| (sc, m)));
    let (sc, model) = match loaded {
        Ok(x) => x,
        Err(e) => {
            eprintln!("error: {e}");
            return if e.is_bad_input() { EXIT_BAD_INPUT } else { 1 };
        }
    };
    let seed_used = args.seed.unwrap_or(sc.seed);
    let mut recorder = None;
    if args.record {
        let path = args
            .out
            .clone()
            .unwrap_or_else(|| default_log_path(&sc.name, seed_used));
        match Recorder::create(&path, args.command_line.clone()) {
            Ok(r) => recorder = Some(r),
            Err(e) => {
                eprintln!("error: {e}");
                return 1;
            }
        }
    }
    if args.progress {
        eprintln!(
            "trilimb {}: scenario '{}' (seed {seed_used}), {} s at dt {} s, {} Hz control",
            env!("CARGO_PKG_VERSION"),
            sc.name,
            sc.duration,
            sc.sim.dt,
            sc.sim.control_rate
        );
    }
    let opts = RunOptions {
        seed: args.seed,
        progress: args.progress,
        stop: Some(stop_flag()),
    };
    let observer: &mut dyn RunObserver = match recorder.as_mut() {
        Some(r) => r,
        None => &mut NoObserver,
    };
    let r = run_observed(&model, &sc, &opts, observer);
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
    if let Some(mut rec) = recorder {
        match rec.close() {
            Ok(()) => println!("  log: {}", rec.path().display()),
            Err(e) => {
                eprintln!("error: {e}");
                return 1;
            }
        }
    }
    if r.verdict.passed() {
        0
    } else {
        1
    }
}

/// `trilimb inspect`: 0 when the file reads, 2 when it is not a readable MCAP file.
pub fn inspect(path: &Path, json: bool) -> u8 {
    match inspect_log(path) {
        Ok(rep) => {
            if json {
                println!("{}", serde_json::to_string_pretty(&rep).unwrap_or_default());
            } else {
                print!("{rep}");
            }
            0
        }
        Err(e) => {
            eprintln!("error: {e}");
            EXIT_BAD_INPUT
        }
    }
}
