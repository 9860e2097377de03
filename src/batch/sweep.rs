//! `trilimb sweep` and `trilimb merge`: many randomised runs of one scenario (each seed
//! draws its own `[randomize]` values), in parallel, optionally one shard of the seeds per
//! process; a report with the success rate and its Wilson 95% interval, failure reasons by
//! count and the distributions of time to goal and minimum clearance. Per-run JSON lines
//! carry everything the report needs, so shards merge into exactly the unsharded report.

use super::default_log_path;
use crate::model::RobotModel;
use crate::record::Recorder;
use crate::runner::{run_observed, NoObserver, RunObserver, RunOptions};
use crate::scenario::Scenario;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Which runs keep their MCAP log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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
    pub timing: Timing,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Timing {
    /// s of wall time of the run, and the median wall time of its planning phases.
    pub wall: f64,
    pub plan_median: Option<f64>,
}

/// The seeds a (shard of a) sweep runs, in order.
pub fn seeds(base: u64, runs: u64, shard: Option<(u64, u64)>) -> Vec<u64> {
    (0..runs)
        .filter(|i| shard.is_none_or(|(k, n)| i % n == k))
        .map(|i| base + i)
        .collect()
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

/// Runs one seed of the sweep.
pub fn run_one(model: &RobotModel, sc: &Scenario, seed: u64, opts: &SweepOptions) -> RunLine {
    let log_path = default_log_path(&sc.name, seed);
    let mut recorder = match opts.record {
        RecordMode::None => None,
        _ => Recorder::create(&log_path, opts.command_line.clone()).ok(),
    };
    let run_opts = RunOptions {
        seed: Some(seed),
        progress: false,
        stop: Some(opts.stop.clone()),
        max_wall: Some(opts.max_wall),
    };
    let observer: &mut dyn RunObserver = match recorder.as_mut() {
        Some(r) => r,
        None => &mut NoObserver,
    };
    let r = run_observed(model, sc, &run_opts, observer);
    let passed = r.verdict.passed();
    let mut log = None;
    if let Some(mut rec) = recorder {
        if rec.close().is_ok() {
            if passed && opts.record == RecordMode::Failing {
                let _ = std::fs::remove_file(&log_path);
            } else {
                log = Some(log_path.display().to_string());
            }
        }
    }
    let mut plan_times = r.metrics.plan_times.clone();
    RunLine {
        scenario: sc.name.clone(),
        planner: sc.task.planner.clone(),
        seed,
        drawn: serde_json::to_value(sc.drawn(seed)).unwrap_or_default(),
        status: r.verdict.status.name().to_string(),
        passed,
        failed: r.verdict.failed().map(|c| c.name.clone()).collect(),
        measured: r.verdict.failed_measured(),
        sim_time: r.metrics.sim_time,
        time_to_goal: r.metrics.task_time.filter(|_| r.metrics.task_complete),
        min_clearance: Some(r.metrics.min_clearance).filter(|c| c.is_finite()),
        log,
        timing: Timing {
            wall: r.wall_time,
            plan_median: median(&mut plan_times),
        },
    }
}

/// Runs the sweep's seeds on `opts.threads` workers; lines come back in seed order. Seeds
/// not started when the stop flag rises are left out.
pub fn run_sweep(model: &RobotModel, sc: &Scenario, opts: &SweepOptions) -> Vec<RunLine> {
    let list = seeds(opts.base_seed, opts.runs, opts.shard);
    let bar = indicatif::ProgressBar::new(list.len() as u64);
    if opts.progress && std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        bar.set_style(
            indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} runs, {elapsed} {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
    } else {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let work = || -> Vec<Option<RunLine>> {
        list.par_iter()
            .map(|&seed| {
                if opts.stop.load(Ordering::SeqCst) {
                    return None;
                }
                let l = run_one(model, sc, seed, opts);
                bar.inc(1);
                Some(l)
            })
            .collect()
    };
    let lines = match rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads)
        .build()
    {
        Ok(pool) => pool.install(work),
        Err(_) => work(),
    };
    bar.finish_and_clear();
    lines.into_iter().flatten().collect()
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

/// The report of a set of run lines (sorted by seed first).
pub fn report(lines: &[RunLine]) -> String {
    use std::fmt::Write;
    let n = lines.len() as u64;
    let k = lines.iter().filter(|l| l.passed).count() as u64;
    let (lo, hi) = wilson(k, n);
    let mut s = String::new();
    let name = lines.first().map(|l| l.scenario.as_str()).unwrap_or("-");
    let planner = lines.first().map(|l| l.planner.as_str()).unwrap_or("-");
    let seeds = match (lines.first(), lines.last()) {
        (Some(a), Some(b)) => format!("seeds {}..={}", a.seed, b.seed),
        _ => "no runs".into(),
    };
    let _ = writeln!(s, "sweep {name} ({planner}), {n} runs, {seeds}");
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

/// Reads and merges result files (JSON lines) into seed order. Err: a file that cannot be
/// read, a line that is not a run line (file:line named), or a seed that appears twice.
pub fn merge(files: &[PathBuf]) -> Result<Vec<RunLine>, String> {
    let mut all = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(f).map_err(|e| format!("{}: {e}", f.display()))?;
        for (i, line) in text.lines().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let l: RunLine = serde_json::from_str(line).map_err(|e| {
                format!(
                    "{}: line {}: not a sweep result line: {e}",
                    f.display(),
                    i + 1
                )
            })?;
            all.push(l);
        }
    }
    all.sort_by_key(|l| l.seed);
    if let Some(w) = all.windows(2).find(|w| w[0].seed == w[1].seed) {
        return Err(format!(
            "seed {} appears in more than one result line",
            w[0].seed
        ));
    }
    Ok(all)
}
