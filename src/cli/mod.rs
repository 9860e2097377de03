//! The command implementations behind `main`: they print and return an exit code.
//!
//! Exit codes, the same for every command: 0 pass (every run passed, or the command did
//! what it was asked), 1 fail (a run failed, was interrupted or timed out), 2 bad input
//! (nothing ran, no log was written), 3 an output could not be written (a log, the JUnit
//! report, standard output): the run stops when its log cannot be written. A closed
//! standard output (`trilimb inspect LOG --json | head -1`) ends the output quietly.

mod app;
mod batch;
pub mod channels;
mod model;
pub mod reference;
pub mod report;
mod run;

pub use app::main_with;
pub use batch::{compare, merge, suite, sweep, SuiteArgs, SweepArgs};
pub use model::model;
pub use run::{inspect, run, RunArgs};

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// Exit code: every run passed (or the command did what it was asked).
pub const EXIT_PASS: u8 = 0;
/// Exit code: a run failed, was interrupted or timed out.
pub const EXIT_FAIL: u8 = 1;
/// Exit code of a bad-input error.
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit code: a log, report or standard output could not be written.
pub const EXIT_WRITE_ERROR: u8 = 3;

/// Standard output of a command. A closed pipe ends the output quietly (the reader has
/// what it wanted); any other write error is kept and turns the exit code into
/// [`EXIT_WRITE_ERROR`].
#[derive(Default)]
pub struct Out {
    closed: bool,
    error: Option<std::io::Error>,
}

impl Out {
    /// Writes `s` and flushes it.
    pub fn print(&mut self, s: &str) {
        if self.closed || self.error.is_some() {
            return;
        }
        let mut o = std::io::stdout().lock();
        match o.write_all(s.as_bytes()).and_then(|_| o.flush()) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => self.closed = true,
            Err(e) => self.error = Some(e),
        }
    }

    /// Writes `s` and a newline.
    pub fn line(&mut self, s: &str) {
        self.print(&format!("{s}\n"));
    }

    /// Whether the output can no longer be written (a closed pipe or an error).
    pub fn gone(&self) -> bool {
        self.closed || self.error.is_some()
    }

    /// The command's exit code: `code`, or [`EXIT_WRITE_ERROR`] (with a message) when
    /// writing failed for another reason than a closed pipe.
    pub fn finish(self, code: u8) -> u8 {
        match self.error {
            Some(e) => {
                say!("error: writing to standard output: {e}");
                EXIT_WRITE_ERROR
            }
            None => code,
        }
    }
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

/// The exit code of a library error: 2 for bad input, else 1 (the message is printed).
fn report_error(e: &crate::error::Error) -> u8 {
    say!("error: {e}");
    if e.is_bad_input() {
        EXIT_BAD_INPUT
    } else {
        EXIT_FAIL
    }
}

/// Loads a scenario and its robot model, with `planner` in place of the scenario's own,
/// or the external planner of the command line `external` (`--external`). Err: the exit
/// code (the message is printed).
fn load(
    path: &std::path::Path,
    planner: Option<&str>,
    external: Option<&str>,
) -> Result<(crate::scenario::Scenario, crate::model::RobotModel), u8> {
    let (mut sc, model) = crate::batch::load(path).map_err(|e| report_error(&e))?;
    let bad = |e: crate::error::BadInput| {
        say!("error: bad input: {e}");
        EXIT_BAD_INPUT
    };
    if let Some(c) = external {
        crate::batch::set_external(&mut sc, c).map_err(bad)?;
    }
    if let Some(p) = planner {
        crate::batch::override_planner(&mut sc, p).map_err(bad)?;
    }
    Ok((sc, model))
}

/// Parsers of option values (clap `value_parser`s): each refuses what would make a
/// command misbehave, with a message naming the bound.
pub mod parse {
    use crate::batch::{MAX_RUNS, MAX_THREADS};

    /// Most wall-clock seconds `--max-wall` may give (30 days).
    pub const MAX_WALL: f64 = 30.0 * 86_400.0;

    /// `--max-wall SECONDS`: a finite number of seconds in (0, 30 days] (NaN would switch
    /// the watchdog off).
    pub fn seconds(s: &str) -> Result<f64, String> {
        let v: f64 = s
            .trim()
            .parse()
            .map_err(|_| format!("'{s}' is not a number of seconds"))?;
        if !v.is_finite() || v <= 0.0 || v > MAX_WALL {
            return Err(format!(
                "{s} s: must be a finite number of seconds above 0 and at most {MAX_WALL}"
            ));
        }
        Ok(v)
    }

    /// `--runs N`: 1..=[`MAX_RUNS`].
    pub fn runs(s: &str) -> Result<u64, String> {
        let v: u64 = s
            .trim()
            .parse()
            .map_err(|_| format!("'{s}' is not a whole number"))?;
        if v == 0 || v > MAX_RUNS {
            return Err(format!("{v}: must be in 1..={MAX_RUNS}"));
        }
        Ok(v)
    }

    /// `--threads N`: 1..=[`MAX_THREADS`].
    pub fn threads(s: &str) -> Result<usize, String> {
        let v: usize = s
            .trim()
            .parse()
            .map_err(|_| format!("'{s}' is not a whole number"))?;
        if v == 0 || v > MAX_THREADS {
            return Err(format!(
                "{v}: must be in 1..={MAX_THREADS} (leave it out for one per core)"
            ));
        }
        Ok(v)
    }

    /// `--cup-limit-scale K`: a finite factor in [0.001, 1000] (the bounds of the
    /// scenario's `[randomize]` factors).
    pub fn scale(s: &str) -> Result<f64, String> {
        let v: f64 = s
            .trim()
            .parse()
            .map_err(|_| format!("'{s}' is not a number"))?;
        if !v.is_finite() || !(0.001..=1000.0).contains(&v) {
            return Err(format!("{s}: must be a finite factor in [0.001, 1000]"));
        }
        Ok(v)
    }

    /// `--shard I/N`: 0 <= I < N <= [`MAX_RUNS`].
    pub fn shard(s: &str) -> Result<(u64, u64), String> {
        crate::batch::sweep::parse_shard(s)
    }

    /// A seed range `FIRST..=LAST` (both included), the way trilimb writes seed ranges
    /// everywhere; a single seed `S` is `S..=S`. At most [`MAX_RUNS`] seeds.
    pub fn seed_range(s: &str) -> Result<(u64, u64), String> {
        let (a, b) = match s.split_once("..=") {
            Some((a, b)) => (a, b),
            None if !s.contains("..") => (s, s),
            None => {
                return Err(format!(
                    "'{s}': write a seed range as FIRST..=LAST (both included), e.g. 0..=9"
                ))
            }
        };
        let num = |x: &str| {
            x.trim()
                .parse::<u64>()
                .map_err(|_| format!("'{s}': '{x}' is not a seed (a whole number)"))
        };
        let (a, b) = (num(a)?, num(b)?);
        if b < a {
            return Err(format!("'{s}': the last seed is before the first"));
        }
        if b - a >= MAX_RUNS {
            return Err(format!("'{s}': more than {MAX_RUNS} seeds"));
        }
        Ok((a, b))
    }
}
