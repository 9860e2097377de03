//! `trilimb suite`, `sweep`, `merge` and `compare`.

use super::{load, stop_flag, Out, EXIT_BAD_INPUT, EXIT_FAIL, EXIT_PASS, EXIT_WRITE_ERROR};
use crate::batch::sweep::{RecordMode, RunLine};
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::Mutex;

/// `trilimb compare SCENARIO --planners a,b --seeds FIRST..=LAST [--kinematic]
/// [--cup-limit-scale K] [--json]`: 0 when it ran, 1 when SIGINT or SIGTERM stopped it
/// (the table, or JSON, of the runs that finished is still written, and stderr says how
/// many did), 2 on bad input, 3 when standard output could not be written. Each finished
/// run is reported on stderr as it finishes.
pub fn compare(
    path: &Path,
    planners: &[String],
    seeds: (u64, u64),
    mut opts: crate::batch::compare::CompareOptions,
    json: bool,
    external: Option<&str>,
) -> u8 {
    let stop = stop_flag();
    opts.stop = Some(stop.clone());
    let kinematic = opts.kinematic;
    let (sc, model) = match load(path, None, external) {
        Ok(x) => x,
        Err(code) => return code,
    };
    if sc.task.reach.is_none() {
        say!(
            "error: bad input: {}: task.reach: compare needs a reach task",
            path.display()
        );
        return EXIT_BAD_INPUT;
    }
    let seeds: Vec<u64> = (seeds.0..=seeds.1).collect();
    say!(
        "compare {}{}: {} planners x {} seeds = {} runs",
        sc.name,
        if kinematic { " (kinematic)" } else { "" },
        planners.len(),
        seeds.len(),
        planners.len() * seeds.len()
    );
    let cup_limit_scale = opts.cup_limit_scale;
    let done = crate::batch::compare::compare_with(
        &model,
        &sc,
        planners,
        &seeds,
        opts,
        &|r, done, total| {
            say!(
                "  [{done}/{total}] {} seed {}: {}",
                r.planner,
                r.seed,
                if r.passed { "PASS" } else { "FAIL" }
            );
        },
    );
    let (runs, summaries) = match done {
        Ok(x) => x,
        Err(e) => {
            say!("error: bad input: {}: {e}", path.display());
            return EXIT_BAD_INPUT;
        }
    };
    let mut out = Out::default();
    if json {
        out.line(
            &serde_json::json!({
                "scenario": sc.name,
                "mode": if kinematic { "kinematic" } else { "physical" },
                "cup_limit_scale": cup_limit_scale,
                "interrupted": stop.load(Ordering::SeqCst),
                "summary": summaries,
                "runs": runs,
            })
            .to_string(),
        );
    } else {
        out.print(&crate::batch::compare::table(&sc.name, &summaries));
    }
    let total = planners.len() * seeds.len();
    if stop.load(Ordering::SeqCst) {
        say!(
            "interrupted: {} of {total} runs finished; the table is of those (runs cut short are left out)",
            runs.len()
        );
        return out.finish(EXIT_FAIL);
    }
    out.finish(EXIT_PASS)
}

/// Options of `trilimb suite`.
pub struct SuiteArgs {
    pub dir: PathBuf,
    pub json: bool,
    pub junit: Option<PathBuf>,
    /// Worker threads (None: one per core).
    pub threads: Option<usize>,
    pub record: bool,
    pub max_wall: f64,
    pub command_line: String,
}

/// `trilimb suite [DIR]`: 0 when every scenario passes, 2 when a file is bad input (or the
/// folder cannot be read), 3 when a log, the JUnit report or standard output cannot be
/// written,
/// else 1.
pub fn suite(args: &SuiteArgs) -> u8 {
    let files = match crate::batch::suite::discover(&args.dir) {
        Ok(f) if !f.is_empty() => f,
        Ok(_) => {
            say!("error: {}: no scenario files (*.toml)", args.dir.display());
            return EXIT_BAD_INPUT;
        }
        Err(e) => {
            say!("error: {}: cannot read the folder: {e}", args.dir.display());
            return EXIT_BAD_INPUT;
        }
    };
    if let Some(path) = &args.junit {
        let inputs = crate::batch::suite::inputs_of(&files);
        let is_xml = |head: &[u8]| {
            let t = String::from_utf8_lossy(head);
            let t = t.trim_start();
            t.starts_with("<?xml") || t.starts_with("<testsuites")
        };
        if let Err(e) = crate::batch::log::check_output_file(
            path,
            "--junit",
            &inputs,
            "a JUnit XML report",
            &is_xml,
        ) {
            say!("error: bad input: {e}");
            return EXIT_BAD_INPUT;
        }
    }
    let started = std::time::Instant::now();
    let opts = crate::batch::suite::SuiteOptions {
        record: args.record,
        threads: args.threads.unwrap_or(0),
        stop: stop_flag(),
        max_wall: args.max_wall,
        progress: !args.json,
        command_line: args.command_line.clone(),
    };
    let cases = crate::batch::suite::run_suite(&files, &opts);
    let wall = started.elapsed().as_secs_f64();
    let mut code = crate::batch::suite::exit_code(&cases);
    if let Some(path) = &args.junit {
        let name = format!("trilimb suite {}", args.dir.display());
        if let Err(e) = std::fs::write(path, crate::batch::suite::junit(&name, &cases, wall)) {
            say!(
                "error: {}: cannot write the JUnit report: {e}",
                path.display()
            );
            code = EXIT_WRITE_ERROR;
        }
    }
    let mut out = Out::default();
    if args.json {
        for c in &cases {
            out.line(&serde_json::to_string(c).unwrap_or_default());
        }
    } else {
        out.print(&crate::batch::suite::table(&cases));
        out.line(&format!("wall time {wall:.1} s"));
    }
    if opts.stop.load(Ordering::SeqCst) {
        let done = cases.iter().filter(|c| c.status != "not_run").count();
        say!(
            "interrupted: {done} of {} scenarios ran (their logs are finished)",
            cases.len()
        );
    }
    out.finish(code)
}

/// Options of `trilimb sweep`.
pub struct SweepArgs {
    pub scenario: PathBuf,
    pub runs: u64,
    pub seed: u64,
    pub planner: Option<String>,
    /// `--external "PROGRAM ARG..."`: with this external planner.
    pub external: Option<String>,
    pub shard: Option<(u64, u64)>,
    /// Worker threads (None: one per core).
    pub threads: Option<usize>,
    pub json: bool,
    pub record: RecordMode,
    pub max_wall: f64,
    pub command_line: String,
    /// `--vary KEY=FROM:TO:STEP`: the runs for each value of a scenario key.
    pub vary: Option<String>,
    /// `--report DIR`: the sweep's figures.
    pub report: Option<PathBuf>,
}

/// The exit code of a sweep's or merge's lines, with the messages for what did not finish.
fn lines_code(lines: &[RunLine]) -> u8 {
    if let Some(e) = lines.iter().find_map(|l| l.log_error.as_deref()) {
        say!("error: {e}: the sweep stopped there");
        return EXIT_WRITE_ERROR;
    }
    crate::batch::sweep::exit_code(lines)
}

/// `trilimb sweep`: 0 when every run passed, 1 when one failed or was interrupted, 2 on bad
/// input, 3 when a log or standard output could not be written. With `--json` each run's
/// line is written (and flushed) as soon as every earlier seed has finished.
pub fn sweep(args: &SweepArgs) -> u8 {
    let (sc, model) = match load(
        &args.scenario,
        args.planner.as_deref(),
        args.external.as_deref(),
    ) {
        Ok(x) => x,
        Err(code) => return code,
    };
    if let Err(e) = crate::batch::sweep::check_runs(args.seed, args.runs) {
        say!("error: bad input: {e}");
        return EXIT_BAD_INPUT;
    }
    let shard = match args.shard {
        Some(s) => Some(s),
        None => match crate::batch::sweep::shard_from_env(|k| std::env::var(k).ok()) {
            Ok(x) => x,
            Err(e) => {
                say!("error: bad input: {e}");
                return EXIT_BAD_INPUT;
            }
        },
    };
    let total = crate::batch::sweep::seeds(args.seed, args.runs, shard).len();
    if total == 0 {
        let (i, n) = shard.unwrap_or((0, 1));
        say!(
            "error: bad input: shard {i}/{n} of {} runs holds no seed (more shards than runs)",
            args.runs
        );
        return EXIT_BAD_INPUT;
    }
    if let Some(dir) = &args.report {
        let inputs = crate::batch::input_files(&sc, &model);
        if let Err(e) = crate::batch::log::check_output_dir(dir, "--report", &inputs) {
            say!("error: bad input: {e}");
            return EXIT_BAD_INPUT;
        }
    }
    if args.record != RecordMode::None {
        let first = crate::batch::default_log_path(&sc.name, args.seed);
        if let Err(e) =
            crate::batch::log::check_log_path(&first, &crate::batch::input_files(&sc, &model))
        {
            say!("error: bad input: {e}");
            return EXIT_BAD_INPUT;
        }
    }
    let stop = stop_flag();
    let opts = crate::batch::sweep::SweepOptions {
        runs: args.runs,
        base_seed: args.seed,
        shard,
        threads: args.threads.unwrap_or(0),
        record: args.record,
        stop: stop.clone(),
        max_wall: args.max_wall,
        progress: true,
        command_line: args.command_line.clone(),
    };
    let out = Mutex::new(Out::default());
    let json = args.json;
    let on_line = |l: &RunLine| {
        if json {
            let mut o = out.lock().unwrap_or_else(|p| p.into_inner());
            o.line(&serde_json::to_string(l).unwrap_or_default());
            // Nobody reads the lines any more: start no more runs.
            if o.gone() {
                stop.store(true, Ordering::SeqCst);
            }
        }
    };
    let lines = match &args.vary {
        None => crate::batch::sweep::run_sweep(&model, &sc, &opts, &on_line),
        Some(spec) => {
            match crate::vary::parse(spec).and_then(|v| crate::vary::run(&model, &sc, &v, &opts)) {
                Ok(l) => {
                    l.iter().for_each(on_line);
                    l
                }
                Err(e) => {
                    say!("error: bad input: {e}");
                    return EXIT_BAD_INPUT;
                }
            }
        }
    };
    if let Some(dir) = &args.report {
        if let Err(e) = crate::report::print_written(crate::report::sweep_report(&lines, dir)) {
            say!("error: {e}");
            return EXIT_WRITE_ERROR;
        }
    }
    let mut out = out.into_inner().unwrap_or_else(|p| p.into_inner());
    let report = crate::batch::sweep::report(&lines);
    if json {
        say!("{}", report.trim_end());
    } else {
        out.print(&report);
    }
    if stop.load(Ordering::SeqCst) && !out.gone() {
        let interrupted = lines.iter().filter(|l| l.interrupted()).count();
        say!(
            "interrupted: {} of {total} runs completed, {interrupted} ended early (verdict interrupted), {} not started",
            lines.len() - interrupted,
            total - lines.len()
        );
    }
    let code = lines_code(&lines).max(if lines.len() < total { 1 } else { 0 });
    out.finish(code)
}

/// `trilimb merge RESULTS...`: the report of shard outputs together (with --json the run
/// lines in seed order): 0 when every run passed, 1 when one failed or was interrupted, 2
/// when a file is unreadable, not sweep output or of another sweep, 3 when standard output
/// could not be written.
pub fn merge(files: &[PathBuf], json: bool) -> u8 {
    let lines = match crate::batch::sweep::merge(files) {
        Ok(l) => l,
        Err(e) => {
            say!("error: bad input: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    let mut out = Out::default();
    let report = crate::batch::sweep::report(&lines);
    if json {
        for l in &lines {
            out.line(&serde_json::to_string(l).unwrap_or_default());
        }
        say!("{}", report.trim_end());
    } else {
        out.print(&report);
    }
    out.finish(crate::batch::sweep::exit_code(&lines))
}
