//! `trilimb run` and `trilimb inspect`.

use super::{load, stop_flag, Out, EXIT_BAD_INPUT, EXIT_FAIL, EXIT_PASS, EXIT_WRITE_ERROR};
use crate::batch::default_log_path;
use crate::batch::log::{check_log_path, LogSink};
use crate::record::inspect::inspect as inspect_log;
use crate::run::{run_observed, NoObserver, RunObserver, RunOptions};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options of `trilimb run`.
pub struct RunArgs {
    pub scenario: PathBuf,
    pub seed: Option<u64>,
    pub progress: bool,
    pub out: Option<PathBuf>,
    pub record: bool,
    pub command_line: String,
    /// s of wall time, loading included, before the run is stopped with the verdict
    /// `timeout`.
    pub max_wall: f64,
    /// Run with this planner instead of the scenario's.
    pub planner: Option<String>,
    /// `--external "PROGRAM ARG..."`: with this external planner.
    pub external: Option<String>,
    /// Serve the run live on HOST:PORT (`--live`), paced at `rate` × real time.
    pub live: Option<String>,
    pub rate: f64,
    /// s to wait for a live client before the run starts (`--wait-for-client`).
    pub wait_for_client: Option<f64>,
}

/// `[ok]` or `[FAIL]`, padded so that the names after it line up.
pub fn mark(passed: bool) -> String {
    format!("{:<6}", if passed { "[ok]" } else { "[FAIL]" })
}

/// `trilimb run`: returns 0 pass, 1 fail, 2 bad input, 3 the log could not be written.
pub fn run(args: &RunArgs) -> u8 {
    let started = Instant::now();
    let (sc, model) = match load(
        &args.scenario,
        args.planner.as_deref(),
        args.external.as_deref(),
    ) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let seed_used = args.seed.unwrap_or(sc.seed);
    let mut out = Out::default();
    if args.wait_for_client.is_some() && args.live.is_none() {
        say!("error: bad input: --wait-for-client needs --live");
        return EXIT_BAD_INPUT;
    }
    // The watchdog covers loading too.
    let budget = args.max_wall - started.elapsed().as_secs_f64();
    if budget <= 0.0 {
        out.line(&format!(
            "FAIL (timeout) {} (seed {seed_used}): loading took {:.2} s, more than --max-wall {} s",
            sc.name,
            started.elapsed().as_secs_f64(),
            args.max_wall
        ));
        return out.finish(EXIT_FAIL);
    }
    let mut sink = None;
    if args.record {
        let path = args
            .out
            .clone()
            .unwrap_or_else(|| default_log_path(&sc.name, seed_used));
        if let Err(e) = check_log_path(&path, &crate::batch::input_files(&sc, &model)) {
            say!("error: bad input: {e}");
            return EXIT_BAD_INPUT;
        }
        match LogSink::create(&path, args.command_line.clone(), Some(stop_flag())) {
            Ok(s) => sink = Some(s),
            Err(e) => {
                say!("error: {e}");
                return EXIT_WRITE_ERROR;
            }
        }
    }
    // The live view: on the log's recorder, or on one of its own without a file.
    let mut bare = None;
    let operator = match &args.live {
        Some(addr) => {
            let rec = match sink.as_mut().and_then(|s| s.recorder_mut()) {
                Some(r) => r,
                None => bare.insert(crate::record::Recorder::without_file(
                    args.command_line.clone(),
                )),
            };
            match crate::record::live::serve(rec, addr, args.rate) {
                Ok(inbox) => Some(inbox),
                Err(e) => {
                    say!("error: bad input: {e}");
                    return EXIT_BAD_INPUT;
                }
            }
        }
        None => None,
    };
    if args.progress {
        say!(
            "trilimb {}: scenario '{}' (seed {seed_used}), {} s at dt {} s, {} Hz control",
            env!("CARGO_PKG_VERSION"),
            sc.name,
            sc.duration,
            sc.sim.dt,
            sc.sim.control_rate
        );
    }
    let stop = sink.as_ref().map_or_else(stop_flag, |s| s.stop_flag());
    if let Some(rec) = bare
        .as_mut()
        .or_else(|| sink.as_mut().and_then(|s| s.recorder_mut()))
    {
        if let Some(wait) = args.wait_for_client {
            // The clock starts when a client has subscribed: the run's wall-clock limit
            // counts from its start, after the wait.
            say!("live: waiting up to {wait} s for a client to subscribe");
            let joined = rec.wait_for_client(wait);
            say!(
                "live: {}, the run starts",
                if joined {
                    "a client subscribed"
                } else {
                    "no client subscribed"
                }
            );
        }
        let deadline = std::time::Duration::try_from_secs_f64(budget)
            .ok()
            .and_then(|d| Instant::now().checked_add(d));
        rec.live_limits(Some(stop.clone()), deadline);
    }
    let opts = RunOptions {
        seed: args.seed,
        progress: args.progress,
        stop: Some(stop),
        interrupt: Some(stop_flag()),
        max_wall: Some(budget),
        operator,
    };
    let observer: &mut dyn RunObserver = match (sink.as_mut(), bare.as_mut()) {
        (Some(s), _) => s,
        (None, Some(r)) => r,
        (None, None) => &mut NoObserver,
    };
    let r = run_observed(&model, &sc, &opts, observer);
    // A log that could not be written stopped the run: that is the outcome to report.
    let log = sink.map(|s| s.finish());
    if let Some(Err(e)) = &log {
        say!(
            "error: {e}; the run was stopped at {:.3} s and no log was kept",
            r.metrics.sim_time
        );
        return EXIT_WRITE_ERROR;
    }
    out.line(&format!(
        "{} {} (seed {})",
        r.verdict.status.label(),
        sc.name,
        r.seed
    ));
    for c in &r.verdict.criteria {
        out.line(&format!(
            "  {} {:<24} {}  (expected {})",
            mark(c.passed),
            c.name,
            c.measured,
            c.expected
        ));
    }
    for (limb, pull, shear, peel) in &r.metrics.peak_cup_loads {
        out.line(&format!("  cup {limb} peak load while held: pull {pull:.1} N, shear {shear:.1} N, peel {peel:.2} N·m"));
    }
    if r.metrics.planning_calls > 0 {
        out.line(&format!(
            "  planning ({} clock, cpu_factor {}): {} calls, latency median {:.1} ms, max {:.1} ms",
            sc.planning.clock.name(),
            sc.planning.cpu_factor,
            r.metrics.planning_calls,
            r.metrics.planning_latency_p50 * 1e3,
            r.metrics.planning_latency_max * 1e3
        ));
    }
    out.line(&format!(
        "  simulated {:.3} s in {:.2} s wall ({:.1}x real time)",
        r.metrics.sim_time,
        r.wall_time,
        r.metrics.sim_time / r.wall_time.max(1e-9)
    ));
    // Why a run ended before its duration, when the verdict does not say it.
    if let (Some(done), Some(hold)) = (r.metrics.task_time, sc.end_after_done) {
        if r.metrics.sim_time < sc.duration - sc.sim.dt {
            out.line(&format!(
                "  ended at {:.3} s of {} s: the task was done at {done:.3} s and the scenario's end_after_done holds the end state {hold} s",
                r.metrics.sim_time, sc.duration
            ));
        }
    }
    if let (Some(why), Some(hold)) = (&r.metrics.task_failure, sc.end_after_fail) {
        if r.metrics.task_time.is_none() && r.metrics.sim_time < sc.duration - sc.sim.dt {
            out.line(&format!(
                "  ended at {:.3} s of {} s: the task failed ({why}) and the scenario's end_after_fail ends the run {hold} s later",
                r.metrics.sim_time, sc.duration
            ));
        }
    }
    if let Some(Ok(path)) = &log {
        out.line(&format!("  log: {}", path.display()));
        out.line(&format!(
            "  next: {} inspect {}   or open it in Foxglove or Lichtblick (File > Open local file; layout {}; time display: seconds)",
            invoked_as(),
            path.display(),
            crate::record::layout(&sc)
        ));
    }
    let code = if r.verdict.passed() {
        EXIT_PASS
    } else {
        EXIT_FAIL
    };
    out.finish(code)
}

/// The program as the user ran it (`target/release/trilimb` after `cargo run`, `trilimb`
/// from the PATH), so that the printed `next:` command runs as shown.
fn invoked_as() -> String {
    std::env::args()
        .next()
        .filter(|a| a.contains('/'))
        .unwrap_or_else(|| "trilimb".into())
}

/// `trilimb inspect`: 0 when the file reads, 2 when it is not a readable MCAP file or a
/// record of it is damaged (the report of what reads is printed first).
pub fn inspect(path: &Path, json: bool) -> u8 {
    let mut out = Out::default();
    match inspect_log(path) {
        Ok(rep) => {
            if json {
                out.line(&serde_json::to_string_pretty(&rep).unwrap_or_default());
            } else {
                out.print(&rep.to_string());
            }
            let code = match &rep.damaged {
                Some(d) => {
                    say!("error: {}: damaged: {d}", path.display());
                    EXIT_BAD_INPUT
                }
                None => EXIT_PASS,
            };
            out.finish(code)
        }
        Err(e) => {
            say!("error: {e}");
            EXIT_BAD_INPUT
        }
    }
}
