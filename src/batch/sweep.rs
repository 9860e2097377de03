//! `trilimb sweep` and `trilimb merge`: many randomised runs of one scenario (each seed
//! draws its own `[randomize]` values), in parallel, optionally one shard of the seeds per
//! process; a report with the success rate and its Wilson 95% interval, failure reasons by
//! count and the distributions of time to goal and minimum clearance. Per-run JSON lines
//! carry everything the report needs, so shards merge into exactly the unsharded report.

use super::log::LogSink;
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
    pub log: Option<String>,
    /// Why the run's log could not be written (the run was stopped there).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log_error: Option<String>,
    /// Digest of the scenario, model and rule files ([`super::inputs_digest`]): `merge`
    /// refuses lines of different inputs.
    #[serde(default)]
    pub inputs: Option<String>,
    pub timing: Timing,
}

impl RunLine {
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
    let pair = match (num("SLURM_ARRAY_TASK_ID")?, num("SLURM_ARRAY_TASK_COUNT")?) {
        (Some(i), Some(n)) => Some((i, n, "SLURM_ARRAY_TASK_ID")),
        _ => match (num("JOB_COMPLETION_INDEX")?, num("TRILIMB_SHARDS")?) {
            (Some(i), Some(n)) => Some((i, n, "JOB_COMPLETION_INDEX")),
            _ => None,
        },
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
            log: None,
            log_error,
            inputs: Some(inputs.to_string()),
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
        log,
        log_error,
        inputs: Some(inputs.to_string()),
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

/// Wilson score interval for `k` successes of `n` at z = 1.96 (95%).
pub fn wilson(k: u64, n: u64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.959_963_984_540_054_f64;
    let (n, p) = (n as f64, k as f64 / n as f64);
    let d = 1.0 + z * z / n;
    let c = (p + z * z / (2.0 * n)) / d;
    let h = z * ((p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt()) / d;
    ((c - h).max(0.0), (c + h).min(1.0))
}

/// min, 10th percentile, median, 90th percentile, max (nearest rank).
pub fn quantiles(v: &[f64]) -> Option<[f64; 5]> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let q = |p: f64| s[((p * (s.len() - 1) as f64).round() as usize).min(s.len() - 1)];
    Some([s[0], q(0.1), q(0.5), q(0.9), s[s.len() - 1]])
}

/// A list of seeds as ranges (`3, 7..=9`), the way trilimb writes seed ranges everywhere.
pub fn seed_list(seeds: &[u64]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < seeds.len() {
        let mut j = i;
        while j + 1 < seeds.len() && seeds[j + 1] == seeds[j] + 1 {
            j += 1;
        }
        parts.push(if j == i {
            seeds[i].to_string()
        } else {
            format!("{}..={}", seeds[i], seeds[j])
        });
        i = j + 1;
    }
    parts.join(", ")
}

/// Equal-width bins of a drawn number in [`report`]'s table.
pub const CATEGORY_BINS: usize = 3;

/// (passed, runs) per category of the drawn values: each text (`obstacle_shape=box`) and
/// truth value (`moving=true`) as it is, each number in [`CATEGORY_BINS`] equal-width bins
/// of its observed range (`perception_latency in [0.100, 0.233)`), arrays by index; texts
/// first (sorted), then each number's bins from low to high.
pub fn categories(lines: &[RunLine]) -> Vec<(String, (u64, u64))> {
    let mut text: BTreeMap<String, (u64, u64)> = BTreeMap::new();
    let mut numbers: BTreeMap<String, Vec<(f64, bool)>> = BTreeMap::new();
    for l in lines {
        let Some(o) = l.drawn.as_object() else {
            continue;
        };
        let mut count = |key: String| {
            let e = text.entry(key).or_default();
            e.0 += u64::from(l.passed);
            e.1 += 1;
        };
        for (k, v) in o {
            let leaves: Vec<(String, &serde_json::Value)> = match v {
                serde_json::Value::Array(a) => a
                    .iter()
                    .enumerate()
                    .map(|(i, x)| (format!("{k}[{i}]"), x))
                    .collect(),
                _ => vec![(k.clone(), v)],
            };
            // A list of texts (one shape per obstacle) counts each distinct text once.
            let mut seen = std::collections::BTreeSet::new();
            for (key, x) in leaves {
                match x {
                    serde_json::Value::String(t) if seen.insert(t.clone()) => {
                        count(format!("{k}={t}"));
                    }
                    serde_json::Value::Bool(b) => count(format!("{key}={b}")),
                    serde_json::Value::Number(n) => {
                        if let Some(x) = n.as_f64() {
                            numbers.entry(key).or_default().push((x, l.passed));
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    let mut out: Vec<(String, (u64, u64))> = text.into_iter().collect();
    for (key, v) in numbers {
        let lo = v.iter().map(|r| r.0).fold(f64::INFINITY, f64::min);
        let hi = v.iter().map(|r| r.0).fold(f64::NEG_INFINITY, f64::max);
        if hi <= lo {
            continue;
        }
        let w = (hi - lo) / CATEGORY_BINS as f64;
        for b in 0..CATEGORY_BINS {
            let (a, z) = (lo + b as f64 * w, lo + (b + 1) as f64 * w);
            let last = b == CATEGORY_BINS - 1;
            let inside = |x: f64| x >= a && (x < z || (last && x <= z));
            let n = v.iter().filter(|r| inside(r.0)).count() as u64;
            let k = v.iter().filter(|r| inside(r.0) && r.1).count() as u64;
            if n > 0 {
                let close = if last { ']' } else { ')' };
                out.push((format!("{key} in [{a:.3}, {z:.3}{close}"), (k, n)));
            }
        }
    }
    out
}

/// The report of a set of run lines (sorted by seed first). Runs that ended as
/// `interrupted` are listed apart and left out of every figure: they say nothing about the
/// robot.
pub fn report(all: &[RunLine]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let name = all.first().map(|l| l.scenario.as_str()).unwrap_or("-");
    let planner = all.first().map(|l| l.planner.as_str()).unwrap_or("-");
    let interrupted: Vec<u64> = all
        .iter()
        .filter(|l| l.interrupted())
        .map(|l| l.seed)
        .collect();
    let lines: Vec<RunLine> = all.iter().filter(|l| !l.interrupted()).cloned().collect();
    let lines = &lines[..];
    let n = lines.len() as u64;
    let k = lines.iter().filter(|l| l.passed).count() as u64;
    let (lo, hi) = wilson(k, n);
    let seeds = match (lines.first(), lines.last()) {
        (Some(a), Some(b)) => format!("seeds {}..={}", a.seed, b.seed),
        _ => "no runs".into(),
    };
    let _ = writeln!(s, "sweep {name} ({planner}), {n} runs, {seeds}");
    if !interrupted.is_empty() {
        let _ = writeln!(
            s,
            "  interrupted (not counted; rerun these seeds and merge): {} runs, seeds {}",
            interrupted.len(),
            seed_list(&interrupted)
        );
    }
    if n == 0 {
        let _ = writeln!(s, "  no completed runs: no success rate");
        return s;
    }
    let _ = writeln!(
        s,
        "  success {k}/{n} = {:.1}% (95% Wilson interval {:.1}%..{:.1}%)",
        if n > 0 {
            100.0 * k as f64 / n as f64
        } else {
            0.0
        },
        100.0 * lo,
        100.0 * hi
    );
    let mut reasons: BTreeMap<&str, usize> = BTreeMap::new();
    for l in lines {
        for f in &l.failed {
            *reasons.entry(f.as_str()).or_default() += 1;
        }
        if !l.passed && l.failed.is_empty() {
            *reasons.entry(l.status.as_str()).or_default() += 1;
        }
    }
    let mut by_count: Vec<(&str, usize)> = reasons.into_iter().collect();
    by_count.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(b.0)));
    if by_count.is_empty() {
        let _ = writeln!(s, "  failure reasons: none");
    } else {
        let _ = writeln!(s, "  failure reasons (runs):");
        for (r, c) in by_count {
            let _ = writeln!(s, "    {c:>5}  {r}");
        }
    }
    let groups = categories(lines);
    if !groups.is_empty() {
        let _ = writeln!(s, "  success by drawn value (95% Wilson interval):");
        for (what, (k, n)) in groups {
            let (lo, hi) = wilson(k, n);
            let _ = writeln!(
                s,
                "    {what:<36} {k:>4}/{n:<4} {:>5.1}%  ({:.1}%..{:.1}%)",
                100.0 * k as f64 / n as f64,
                100.0 * lo,
                100.0 * hi
            );
        }
    }
    let dist = |s: &mut String, what: &str, unit: &str, scale: f64, v: Vec<f64>| match quantiles(&v)
    {
        Some(q) => {
            let _ = writeln!(
                    s,
                    "  {what} ({} runs): min {:.2}, p10 {:.2}, median {:.2}, p90 {:.2}, max {:.2} {unit}",
                    v.len(),
                    q[0] * scale,
                    q[1] * scale,
                    q[2] * scale,
                    q[3] * scale,
                    q[4] * scale
                );
        }
        None => {
            let _ = writeln!(s, "  {what}: no runs");
        }
    };
    dist(
        &mut s,
        "time to goal",
        "s",
        1.0,
        lines.iter().filter_map(|l| l.time_to_goal).collect(),
    );
    dist(
        &mut s,
        "minimum clearance",
        "mm",
        1e3,
        lines.iter().filter_map(|l| l.min_clearance).collect(),
    );
    let logs: Vec<&str> = lines.iter().filter_map(|l| l.log.as_deref()).collect();
    if !logs.is_empty() {
        let _ = writeln!(s, "  logs: {}", logs.join(" "));
    }
    s
}

/// Largest result file `merge` reads (bytes).
pub const MAX_RESULT_BYTES: u64 = 1 << 30;

/// Reads and merges result files (JSON lines) into seed order. A seed whose run was
/// interrupted is replaced by a completed run of the same seed (a rerun). Err: a file that
/// cannot be read or is not a regular file, a line that is not a run line (file:line
/// named), lines of different sweeps (another scenario, planner or input files), a seed
/// completed twice, or no lines at all.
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
                let same = (&l.scenario, &l.planner, &l.inputs)
                    == (&first.scenario, &first.planner, &first.inputs);
                if !same {
                    return Err(format!(
                        "{at}: a run of another sweep ({} with {}, inputs {}) than {first_at} ({} with {}, inputs {}): merge only shards of one sweep",
                        l.scenario,
                        l.planner,
                        l.inputs.as_deref().unwrap_or("-"),
                        first.scenario,
                        first.planner,
                        first.inputs.as_deref().unwrap_or("-"),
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
    // Per seed, a completed run wins over an interrupted one.
    all.sort_by_key(|(l, _)| (l.seed, !l.interrupted()));
    let mut out: Vec<(RunLine, String)> = Vec::with_capacity(all.len());
    for (l, at) in all {
        match out.last_mut() {
            Some((prev, prev_at)) if prev.seed == l.seed => {
                if !prev.interrupted() && !l.interrupted() {
                    return Err(format!(
                        "seed {} was run twice ({prev_at} and {at})",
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
