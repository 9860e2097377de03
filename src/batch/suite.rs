//! `trilimb suite`: every scenario of a folder run in parallel (rayon), each judged and
//! recorded like `trilimb run`, reported as a table, as JSON and as a JUnit XML report so
//! that a CI system shows each scenario as a test case.

use super::default_log_path;
use super::log::{check_log_path, LogSink};
use crate::model::RobotModel;
use crate::run::{run_observed, NoObserver, RunObserver, RunOptions, RunResult};
use crate::scenario::Scenario;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// How a suite runs.
#[derive(Debug, Clone)]
pub struct SuiteOptions {
    /// Record each run to `logs/<scenario>-s<seed>.mcap`.
    pub record: bool,
    /// Worker threads (0: one per core).
    pub threads: usize,
    /// Raised by SIGINT/SIGTERM: running scenarios end `interrupted`, the rest do not start.
    pub stop: Arc<AtomicBool>,
    /// s of wall time per scenario.
    pub max_wall: f64,
    /// Show a progress bar on stderr (only drawn on a terminal).
    pub progress: bool,
    pub command_line: String,
}

/// One scenario's outcome.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SuiteCase {
    pub file: PathBuf,
    pub scenario: String,
    pub planner: String,
    pub seed: u64,
    /// pass, fail, physics_diverged, interrupted, timeout, bad_input, write_error (its
    /// log could not be written: the run stopped at the next control tick), error (the
    /// run panicked), not_run
    pub status: String,
    pub passed: bool,
    /// "criterion: measured (expected ...)" of each failed criterion.
    pub failed: Vec<String>,
    /// The bad-input or I/O error, if the scenario could not run.
    pub error: Option<String>,
    /// s
    pub sim_time: f64,
    pub wall_time: f64,
    pub log: Option<PathBuf>,
}

/// Every file a suite of `files` reads: the scenarios, and the model sidecars, URDFs and
/// rule files of those that load (an output path must be none of them).
pub fn inputs_of(files: &[PathBuf]) -> Vec<PathBuf> {
    let mut out = files.to_vec();
    for f in files {
        let Ok(sc) = Scenario::load(f) else { continue };
        if let Some(c) = &sc.task.compliance {
            out.push(f.parent().unwrap_or(Path::new(".")).join(&c.rules));
        }
        out.push(sc.model_path.clone());
        if let Ok(m) = crate::model::RobotModel::load(&sc.model_path) {
            out.push(m.urdf_path);
        }
    }
    out
}

/// The scenario files of `dir` (`*.toml`), sorted by name.
pub fn discover(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml") && p.is_file())
        .collect();
    v.sort();
    Ok(v)
}

fn case_of_error(file: &Path, status: &str, e: String) -> SuiteCase {
    SuiteCase {
        file: file.to_path_buf(),
        scenario: file
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default(),
        planner: String::new(),
        seed: 0,
        status: status.into(),
        passed: false,
        failed: Vec::new(),
        error: Some(e),
        sim_time: 0.0,
        wall_time: 0.0,
        log: None,
    }
}

/// How one run is done: [`run_observed`], or a stand-in in tests.
pub type Runner =
    dyn Fn(&RobotModel, &Scenario, &RunOptions, &mut dyn RunObserver) -> RunResult + Sync;

/// A scenario file loaded for the suite, with the log path it will write.
struct Loaded {
    sc: Scenario,
    model: RobotModel,
    log: PathBuf,
}

/// Loads every file; gives each loaded scenario its log path: `logs/<name>-s<seed>.mcap`,
/// or, when several files of the suite share a name and seed (two entries must never
/// write one log), `logs/<name>-s<seed>-<file stem>.mcap`.
fn load_all(files: &[PathBuf]) -> Vec<Result<Loaded, Box<SuiteCase>>> {
    let loaded: Vec<Result<(Scenario, RobotModel), Box<SuiteCase>>> = files
        .iter()
        .map(|f| {
            super::load(f).map_err(|e| {
                let status = if e.is_bad_input() {
                    "bad_input"
                } else {
                    "error"
                };
                Box::new(case_of_error(f, status, e.to_string()))
            })
        })
        .collect();
    let mut uses: std::collections::HashMap<PathBuf, usize> = Default::default();
    for (sc, _) in loaded.iter().flatten() {
        *uses.entry(default_log_path(&sc.name, sc.seed)).or_default() += 1;
    }
    loaded
        .into_iter()
        .zip(files)
        .map(|(l, f)| {
            let (sc, model) = l?;
            let mut log = default_log_path(&sc.name, sc.seed);
            if uses[&log] > 1 {
                let stem = f.file_stem().unwrap_or_default().to_string_lossy();
                log = log.with_file_name(format!("{}-s{}-{stem}.mcap", sc.name, sc.seed));
            }
            Ok(Loaded { sc, model, log })
        })
        .collect()
}

/// What a panic carried, as text.
fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}

/// Runs one loaded scenario as the suite does. A panic inside the run is caught and
/// reported as this case's `error` (its log removed), so one scenario cannot take the
/// suite down.
fn run_loaded(file: &Path, l: &Loaded, opts: &SuiteOptions, runner: &Runner) -> SuiteCase {
    if opts.stop.load(Ordering::SeqCst) {
        return case_of_error(file, "not_run", "interrupted before it started".into());
    }
    let (sc, model) = (&l.sc, &l.model);
    let mut sink = None;
    if opts.record {
        if let Err(e) = check_log_path(&l.log, &super::input_files(sc, model)) {
            return case_of_error(file, "bad_input", e.to_string());
        }
        match LogSink::create(&l.log, opts.command_line.clone(), Some(opts.stop.clone())) {
            Ok(s) => sink = Some(s),
            Err(e) => return case_of_error(file, WRITE_ERROR, e.to_string()),
        }
    }
    let run_opts = RunOptions {
        seed: None,
        progress: false,
        stop: Some(
            sink.as_ref()
                .map_or_else(|| opts.stop.clone(), |s| s.stop_flag()),
        ),
        interrupt: Some(opts.stop.clone()),
        max_wall: Some(opts.max_wall),
        ..RunOptions::default()
    };
    let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let observer: &mut dyn RunObserver = match sink.as_mut() {
            Some(s) => s,
            None => &mut NoObserver,
        };
        runner(model, sc, &run_opts, observer)
    }));
    let r = match ran {
        Ok(r) => r,
        Err(p) => {
            drop(sink);
            let mut c = case_of_error(
                file,
                "error",
                format!("the run panicked: {}", panic_message(p.as_ref())),
            );
            c.scenario = sc.name.clone();
            c.planner = sc.task.planner.clone();
            c.seed = sc.seed;
            return c;
        }
    };
    let mut log = None;
    let mut error = None;
    if let Some(s) = sink {
        match s.finish() {
            Ok(p) => log = Some(p),
            Err(e) => error = Some(e.to_string()),
        }
    }
    SuiteCase {
        file: file.to_path_buf(),
        scenario: sc.name.clone(),
        planner: sc.task.planner.clone(),
        seed: r.seed,
        status: if error.is_some() {
            WRITE_ERROR.to_string()
        } else {
            r.verdict.status.name().to_string()
        },
        passed: r.verdict.passed() && error.is_none(),
        failed: r
            .verdict
            .failed()
            .map(|c| format!("{}: {} (expected {})", c.name, c.measured, c.expected))
            .chain(
                r.verdict
                    .reason
                    .iter()
                    .filter(|_| !r.verdict.passed())
                    .cloned(),
            )
            .collect(),
        error,
        sim_time: r.metrics.sim_time,
        wall_time: r.wall_time,
        log,
    }
}

/// Runs every file on a pool of `opts.threads` workers; the cases come back in file order.
pub fn run_suite(files: &[PathBuf], opts: &SuiteOptions) -> Vec<SuiteCase> {
    run_suite_with(files, opts, &run_observed)
}

/// [`run_suite`] with each run done by `runner`.
pub fn run_suite_with(files: &[PathBuf], opts: &SuiteOptions, runner: &Runner) -> Vec<SuiteCase> {
    let loaded = load_all(files);
    let bar = indicatif::ProgressBar::new(files.len() as u64);
    if opts.progress && std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:30} {pos}/{len} scenarios, {elapsed} {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
    } else {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let work = || -> Vec<SuiteCase> {
        files
            .par_iter()
            .zip(loaded.par_iter())
            .map(|(f, l)| {
                let c = match l {
                    Ok(l) => run_loaded(f, l, opts, runner),
                    Err(c) => (**c).clone(),
                };
                bar.inc(1);
                bar.set_message(format!("{} {}", c.scenario, c.status));
                c
            })
            .collect()
    };
    let cases = match rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads)
        .build()
    {
        Ok(pool) => pool.install(work),
        Err(_) => work(),
    };
    bar.finish_and_clear();
    cases
}

/// The status of a case whose log could not be written (a full or read-only disk).
pub const WRITE_ERROR: &str = "write_error";

/// The exit code of a suite: 0 every scenario passed, 2 some file is bad input, 3 some
/// log could not be written, else 1.
pub fn exit_code(cases: &[SuiteCase]) -> u8 {
    if cases.iter().any(|c| c.status == "bad_input") {
        2
    } else if cases.iter().any(|c| c.status == WRITE_ERROR) {
        3
    } else if !cases.is_empty() && cases.iter().all(|c| c.passed) {
        0
    } else {
        1
    }
}

/// The human-readable table.
pub fn table(cases: &[SuiteCase]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| scenario | planner | verdict | sim time | wall time | failed criteria | log |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for c in cases {
        let failed = if let Some(e) = &c.error {
            e.clone()
        } else if c.failed.is_empty() {
            "-".into()
        } else {
            c.failed.join("; ")
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.1} s | {:.2} s | {} | {} |",
            c.scenario,
            if c.planner.is_empty() {
                "-"
            } else {
                &c.planner
            },
            c.status.to_uppercase(),
            c.sim_time,
            c.wall_time,
            failed.replace('|', "/"),
            c.log
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_else(|| "-".into())
        );
    }
    let passed = cases.iter().filter(|c| c.passed).count();
    let _ = writeln!(s, "{passed} of {} scenarios passed", cases.len());
    s
}

fn xml_escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c if (c as u32) < 0x20 && c != '\n' && c != '\t' => o.push(' '),
            c => o.push(c),
        }
    }
    o
}

/// A JUnit XML report: one `testcase` per scenario (classname `trilimb.<planner>`), a
/// `failure` for a scenario that ran and failed, an `error` for one that could not run.
/// `wall_time` (s): the suite's wall-clock time (the cases ran in parallel, so it is not
/// the sum of theirs).
pub fn junit(suite_name: &str, cases: &[SuiteCase], wall_time: f64) -> String {
    let failures = cases
        .iter()
        .filter(|c| !c.passed && c.error.is_none())
        .count();
    let errors = cases.iter().filter(|c| c.error.is_some()).count();
    let time = wall_time;
    let mut s = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    s += &format!(
        "<testsuites name=\"trilimb\" tests=\"{}\" failures=\"{failures}\" errors=\"{errors}\" time=\"{time:.3}\">\n",
        cases.len()
    );
    s += &format!(
        "  <testsuite name=\"{}\" tests=\"{}\" failures=\"{failures}\" errors=\"{errors}\" time=\"{time:.3}\">\n",
        xml_escape(suite_name),
        cases.len()
    );
    for c in cases {
        let class = if c.planner.is_empty() {
            "trilimb".to_string()
        } else {
            format!("trilimb.{}", c.planner)
        };
        s += &format!(
            "    <testcase classname=\"{}\" name=\"{}\" time=\"{:.3}\">\n",
            xml_escape(&class),
            xml_escape(&c.scenario),
            c.wall_time
        );
        if let Some(e) = &c.error {
            s += &format!(
                "      <error message=\"{}\" type=\"{}\"/>\n",
                xml_escape(e),
                xml_escape(&c.status)
            );
        } else if !c.passed {
            let first = c
                .failed
                .first()
                .cloned()
                .unwrap_or_else(|| c.status.clone());
            s += &format!(
                "      <failure message=\"{}\" type=\"{}\">{}</failure>\n",
                xml_escape(&first),
                xml_escape(&c.status),
                xml_escape(&c.failed.join("\n"))
            );
        }
        s += &format!(
            "      <system-out>seed {}; simulated {:.3} s; log {}</system-out>\n",
            c.seed,
            c.sim_time,
            xml_escape(
                &c.log
                    .as_ref()
                    .map(|p| p.display().to_string())
                    .unwrap_or_else(|| "-".into())
            )
        );
        s += "    </testcase>\n";
    }
    s += "  </testsuite>\n</testsuites>\n";
    s
}
