//! `trilimb sweep` and `trilimb merge`: many randomised runs of one scenario (each seed
//! draws its own `[randomize]` values), in parallel, optionally one shard of the seeds per
//! process; a report with the success rate and its Wilson 95% interval, failure reasons by
//! count and the distributions of time to goal and minimum clearance. Per-run JSON lines
//! carry everything the report needs, so shards merge into exactly the unsharded report.

use super::log::LogSink;
pub use super::summary::{categories, quantiles, report, seed_list, wilson, CATEGORY_BINS};
use super::{default_log_path, MAX_RUNS};
use crate::model::RobotModel;
use crate::run::{run_observed, NoObserver, RunObserver, RunOptions};
use crate::scenario::Scenario;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// Which runs keep their MCAP log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RecordMode {
    /// Every run.
    All,
    /// Only runs that did not pass (the default).
    Failing,
    None,
}

/// How a sweep runs.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    pub runs: u64,
    pub base_seed: u64,
    /// Shard `index` of `count`: the runs whose position in the seed list ≡ index mod count.
    pub shard: Option<(u64, u64)>,
    /// Worker threads (0: one per core).
    pub threads: usize,
    pub record: RecordMode,
    pub stop: Arc<AtomicBool>,
    pub max_wall: f64,
    pub progress: bool,
    pub command_line: String,
}

/// One run's result line (`--json`): the seed, the drawn parameters, the verdict and the
/// metrics. Wall-clock figures sit under `timing` (they differ between machines and runs;
/// everything else is reproduced exactly by the same seed).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunLine {
    pub scenario: String,
    pub planner: String,
    pub seed: u64,
    pub drawn: serde_json::Value,
    /// pass, fail, physics_diverged, interrupted, timeout
    pub status: String,
    pub passed: bool,
    /// Names of the failed criteria (the failure reasons).
    pub failed: Vec<String>,
    /// "criterion: measured" of each failed criterion.
    pub measured: Vec<String>,
    /// s of simulated time; s until the planner reported the task done.
    pub sim_time: f64,
    pub time_to_goal: Option<f64>,
    /// m, smallest robot–obstacle clearance (None: no obstacle appeared).
    pub min_clearance: Option<f64>,
    /// s of simulated time the planning clock charged a planner call: median and largest
    /// (None: no call did work). Under `[planning] clock = "measured"` these vary from
    /// run to run.
    #[serde(default)]
    pub planning_latency: Option<[f64; 2]>,
    pub log: Option<String>,
    /// Why the run's log could not be written (the run was stopped there).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log_error: Option<String>,
    /// Digest of the scenario, model and rule files ([`super::inputs_digest`]): `merge`
    /// refuses lines of different inputs.
    #[serde(default)]
    pub inputs: Option<String>,
    /// The key and value of a `sweep --vary` run (its `scenario` is then
    /// `<name>@<key>=<value>`); absent in a plain sweep.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub varied: Option<Varied>,
    pub timing: Timing,
}

/// The scenario key a `sweep --vary` set, and its value in this run.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Varied {
    pub key: String,
    pub value: f64,
}

impl RunLine {
    /// The scenario's name as its file gives it (without a `--vary` value).
    pub fn base_scenario(&self) -> &str {
        match &self.varied {
            Some(_) => self.scenario.split('@').next().unwrap_or(&self.scenario),
            None => &self.scenario,
        }
    }

    /// The run ended early on SIGINT/SIGTERM: it says nothing about the robot, and a
    /// rerun of its seed replaces it in `merge`.
    pub fn interrupted(&self) -> bool {
        self.status == "interrupted"
    }
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Timing {
    /// s of wall time of the run, and the median wall time of its planning phases.
    pub wall: f64,
    pub plan_median: Option<f64>,
}

/// The seeds a (shard of a) sweep runs, in order: the runs `i` of `0..runs` with
/// `i ≡ k mod n` for shard `(k, n)`, seed `base + i` (stepped to, never scanned; the caller
/// checks that the last seed fits a u64, and seeds past it are left out).
pub fn seeds(base: u64, runs: u64, shard: Option<(u64, u64)>) -> Vec<u64> {
    let (k, n) = shard.unwrap_or((0, 1));
    let n = usize::try_from(n.max(1)).unwrap_or(usize::MAX);
    (k..runs)
        .step_by(n)
        .map_while(|i| base.checked_add(i))
        .collect()
}

/// Checks a sweep's size: 1..=[`MAX_RUNS`] runs whose last seed fits a u64. Err: what
/// is wrong, naming the option.
pub fn check_runs(base: u64, runs: u64) -> Result<(), String> {
    if runs == 0 || runs > MAX_RUNS {
        return Err(format!("--runs {runs}: must be in 1..={MAX_RUNS}"));
    }
    if base.checked_add(runs - 1).is_none() {
        return Err(format!(
            "--seed {base} --runs {runs}: the last seed would be past {}",
            u64::MAX
        ));
    }
    Ok(())
}

/// The shard from the environment: Slurm array jobs (`SLURM_ARRAY_TASK_ID`,
/// `SLURM_ARRAY_TASK_COUNT`) or a Kubernetes Indexed Job (`JOB_COMPLETION_INDEX` with the
/// shard count in `TRILIMB_SHARDS`). Err names the variable that is wrong.
pub fn shard_from_env(get: impl Fn(&str) -> Option<String>) -> Result<Option<(u64, u64)>, String> {
    let num = |k: &str| -> Result<Option<u64>, String> {
        get(k)
            .map(|v| {
                v.trim()
                    .parse::<u64>()
                    .map_err(|_| format!("{k}={v} is not a number"))
            })
            .transpose()
    };
    // Half of a pair is a job that meant to shard and did not say how: every pod would run
    // every seed, so it is refused rather than ignored.
    let half = |(ik, nk): (&str, &str)| -> Result<Option<(u64, u64, &'static str)>, String> {
        match (num(ik)?, num(nk)?) {
            (Some(i), Some(n)) => Ok(Some((i, n, if ik.starts_with("SLURM") { "SLURM_ARRAY_TASK_ID" } else { "JOB_COMPLETION_INDEX" }))),
            (Some(_), None) => Err(format!(
                "{ik} is set but {nk} is not: set {nk} to the number of shards (or pass --shard I/N)"
            )),
            (None, Some(_)) => Err(format!(
                "{nk} is set but {ik} is not: set both (or pass --shard I/N)"
            )),
            (None, None) => Ok(None),
        }
    };
    let slurm = half(("SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_COUNT"))?;
    let pair = match slurm {
        Some(p) => Some(p),
        None => half(("JOB_COMPLETION_INDEX", "TRILIMB_SHARDS"))?,
    };
    match pair {
        Some((i, n, k)) if n == 0 || i >= n => {
            Err(format!("{k}={i} is not below the shard count {n}"))
        }
        Some((_, n, k)) if n > MAX_RUNS => Err(format!(
            "{k}: {n} shards, more than the {MAX_RUNS} runs a sweep may have"
        )),
        Some((i, n, _)) => Ok(Some((i, n))),
        None => Ok(None),
    }
}

/// Parses `I/N`.
pub fn parse_shard(s: &str) -> Result<(u64, u64), String> {
    let (i, n) = s
        .split_once('/')
        .ok_or_else(|| format!("--shard {s}: expected I/N"))?;
    let (i, n): (u64, u64) = (
        i.trim()
            .parse()
            .map_err(|_| format!("--shard {s}: I is not a number"))?,
        n.trim()
            .parse()
            .map_err(|_| format!("--shard {s}: N is not a number"))?,
    );
    if n == 0 || i >= n {
        return Err(format!("--shard {s}: need 0 <= I < N"));
    }
    if n > MAX_RUNS {
        return Err(format!(
            "--shard {s}: N is more than the {MAX_RUNS} runs a sweep may have"
        ));
    }
    Ok((i, n))
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

/// Runs one seed of the sweep. `inputs`: [`super::inputs_digest`] of the scenario.
pub fn run_one(
    model: &RobotModel,
    sc: &Scenario,
    seed: u64,
    opts: &SweepOptions,
    inputs: &str,
) -> RunLine {
    let log_path = default_log_path(&sc.name, seed);
    let mut log_error = None;
    let mut sink = match opts.record {
        RecordMode::None => None,
        _ => match LogSink::create(
            &log_path,
            opts.command_line.clone(),
            Some(opts.stop.clone()),
        ) {
            Ok(s) => Some(s),
            Err(e) => {
                log_error = Some(e.to_string());
                None
            }
        },
    };
    let run_opts = RunOptions {
        seed: Some(seed),
        progress: false,
        stop: Some(
            sink.as_ref()
                .map_or_else(|| opts.stop.clone(), |s| s.stop_flag()),
        ),
        interrupt: Some(opts.stop.clone()),
        max_wall: Some(opts.max_wall),
        ..RunOptions::default()
    };
    let r = if log_error.is_some() {
        None
    } else {
        let observer: &mut dyn RunObserver = match sink.as_mut() {
            Some(s) => s,
            None => &mut NoObserver,
        };
        Some(run_observed(model, sc, &run_opts, observer))
    };
    let mut log = None;
    if let Some(s) = sink {
        let keep = r.as_ref().is_some_and(|r| !r.verdict.passed())
            || opts.record == RecordMode::All
            || s.error().is_some();
        if keep {
            match s.finish() {
                Ok(p) => log = Some(p.display().to_string()),
                Err(e) => log_error = Some(e.to_string()),
            }
        } else {
            s.discard();
        }
    }
    let drawn = serde_json::to_value(sc.drawn(seed)).unwrap_or_default();
    let Some(r) = r else {
        // The log could not even be created: the run did not start.
        return RunLine {
            scenario: sc.name.clone(),
            planner: sc.task.planner.clone(),
            seed,
            drawn,
            status: "interrupted".into(),
            passed: false,
            failed: Vec::new(),
            measured: Vec::new(),
            sim_time: 0.0,
            time_to_goal: None,
            min_clearance: None,
            planning_latency: None,
            log: None,
            log_error,
            inputs: Some(inputs.to_string()),
            varied: None,
            timing: Timing {
                wall: 0.0,
                plan_median: None,
            },
        };
    };
    let mut plan_times = r.metrics.plan_times.clone();
    RunLine {
        scenario: sc.name.clone(),
        planner: sc.task.planner.clone(),
        seed,
        drawn,
        status: r.verdict.status.name().to_string(),
        passed: r.verdict.passed() && log_error.is_none(),
        failed: r.verdict.failed().map(|c| c.name.clone()).collect(),
        measured: r.verdict.failed_measured(),
        sim_time: r.metrics.sim_time,
        time_to_goal: r.metrics.task_time.filter(|_| r.metrics.task_complete),
        min_clearance: Some(r.metrics.min_clearance).filter(|c| c.is_finite()),
        planning_latency: (r.metrics.planning_calls > 0).then_some([
            r.metrics.planning_latency_p50,
            r.metrics.planning_latency_max,
        ]),
        log,
        log_error,
        inputs: Some(inputs.to_string()),
        varied: None,
        timing: Timing {
            wall: r.wall_time,
            plan_median: median(&mut plan_times),
        },
    }
}

/// Runs the sweep's seeds on `opts.threads` workers and returns the lines in seed order.
/// Each worker takes the next seed in order, and `on_line` is called with each line as
/// soon as every earlier seed has finished too (in seed order: a `--json` sweep writes
/// its lines as it goes, so a killed sweep keeps what finished). Seeds not started when
/// the stop flag rises, or after a log could not be written, are left out.
pub fn run_sweep(
    model: &RobotModel,
    sc: &Scenario,
    opts: &SweepOptions,
    on_line: &(dyn Fn(&RunLine) + Sync),
) -> Vec<RunLine> {
    let list = seeds(opts.base_seed, opts.runs, opts.shard);
    let inputs = super::inputs_digest(sc, model);
    let bar = indicatif::ProgressBar::new(list.len() as u64);
    if opts.progress && std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        bar.set_style(
            indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} runs, {elapsed} {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
    } else {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let next = AtomicUsize::new(0);
    let halt = AtomicBool::new(false);
    // Finished lines waiting for an earlier seed, and the lines handed out in order.
    let done: Mutex<(BTreeMap<usize, RunLine>, Vec<RunLine>)> =
        Mutex::new((BTreeMap::new(), Vec::new()));
    let work = || loop {
        if opts.stop.load(Ordering::SeqCst) || halt.load(Ordering::SeqCst) {
            break;
        }
        let i = next.fetch_add(1, Ordering::SeqCst);
        let Some(&seed) = list.get(i) else {
            break;
        };
        let l = run_one(model, sc, seed, opts, &inputs);
        if l.log_error.is_some() {
            halt.store(true, Ordering::SeqCst);
        }
        bar.inc(1);
        let mut d = done.lock().unwrap_or_else(|p| p.into_inner());
        d.0.insert(i, l);
        loop {
            let first = d.1.len();
            let Some(l) = d.0.remove(&first) else {
                break;
            };
            on_line(&l);
            d.1.push(l);
        }
    };
    let threads = if opts.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        opts.threads
    };
    match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
        Ok(pool) => pool.scope(|s| {
            for _ in 0..threads.min(list.len().max(1)) {
                s.spawn(|_| work());
            }
        }),
        Err(_) => work(),
    }
    bar.finish_and_clear();
    let (rest, mut lines) = done.into_inner().unwrap_or_else(|p| p.into_inner());
    // Lines after a seed that never started (a halt) are still results: hand them out.
    for (_, l) in rest {
        on_line(&l);
        lines.push(l);
    }
    lines
}

/// The exit code of a set of run lines: 0 when there are runs and every one passed, 1
/// otherwise (a failed or interrupted run, or none at all).
pub fn exit_code(lines: &[RunLine]) -> u8 {
    if !lines.is_empty() && lines.iter().all(|l| l.passed) {
        0
    } else {
        1
    }
}

/// Largest result file `merge` reads (bytes).
pub const MAX_RESULT_BYTES: u64 = 1 << 30;

/// Reads and merges result files (JSON lines) into seed order; the lines of a
/// `sweep --vary` by value (in the order the files first give the values), then seed, as
/// the unsharded sweep writes them. A seed whose run was interrupted is replaced by a
/// completed run of the same seed and value (a rerun). Err: a file that cannot be read or
/// is not a regular file, a line that is not a run line (file:line named), lines of
/// different sweeps (another scenario, planner, input files or varied key), a seed
/// completed twice for one value, or no lines at all.
pub fn merge(files: &[PathBuf]) -> Result<Vec<RunLine>, String> {
    let mut all: Vec<(RunLine, String)> = Vec::new();
    for f in files {
        let text = crate::error::read_text(f, MAX_RESULT_BYTES).map_err(|e| e.to_string())?;
        for (i, line) in text.lines().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let at = format!("{}: line {}", f.display(), i + 1);
            let l: RunLine = serde_json::from_str(line)
                .map_err(|e| format!("{at}: not a sweep result line: {e}"))?;
            if let Some((first, first_at)) = all.first() {
                let id = |l: &RunLine| {
                    (
                        l.base_scenario().to_string(),
                        l.planner.clone(),
                        l.inputs.clone(),
                        l.varied.as_ref().map(|v| v.key.clone()),
                    )
                };
                if id(&l) != id(first) {
                    let vary = |l: &RunLine| {
                        l.varied
                            .as_ref()
                            .map_or(String::new(), |v| format!(", --vary {}", v.key))
                    };
                    return Err(format!(
                        "{at}: a run of another sweep ({} with {}, inputs {}{}) than {first_at} ({} with {}, inputs {}{}): merge only shards of one sweep",
                        l.base_scenario(),
                        l.planner,
                        l.inputs.as_deref().unwrap_or("-"),
                        vary(&l),
                        first.base_scenario(),
                        first.planner,
                        first.inputs.as_deref().unwrap_or("-"),
                        vary(first),
                    ));
                }
            }
            all.push((l, at));
        }
    }
    if all.is_empty() {
        return Err(format!(
            "{}: no result lines",
            files
                .iter()
                .map(|f| f.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    // The values in the order the files first give them.
    let mut values: Vec<u64> = Vec::new();
    for (l, _) in &all {
        let v = l.varied.as_ref().map_or(0, |v| v.value.to_bits());
        if !values.contains(&v) {
            values.push(v);
        }
    }
    let value_index = |l: &RunLine| {
        let v = l.varied.as_ref().map_or(0, |v| v.value.to_bits());
        values.iter().position(|x| *x == v).unwrap_or(0)
    };
    // Per value and seed, a completed run wins over an interrupted one.
    all.sort_by_key(|(l, _)| (value_index(l), l.seed, !l.interrupted()));
    let mut out: Vec<(RunLine, String)> = Vec::with_capacity(all.len());
    for (l, at) in all {
        match out.last_mut() {
            Some((prev, prev_at)) if prev.seed == l.seed && prev.varied == l.varied => {
                if !prev.interrupted() && !l.interrupted() {
                    let of = l
                        .varied
                        .as_ref()
                        .map_or(String::new(), |v| format!(" with {} = {}", v.key, v.value));
                    return Err(format!(
                        "seed {}{of} was run twice ({prev_at} and {at})",
                        l.seed
                    ));
                }
                if prev.interrupted() {
                    *prev = l;
                    *prev_at = at;
                }
            }
            _ => out.push((l, at)),
        }
    }
    Ok(out.into_iter().map(|(l, _)| l).collect())
}
