//! `trilimb compare`: one scenario under several planners and seeds, side by side.

use crate::model::RobotModel;
use crate::run::{run, RunOptions};
use crate::scenario::Scenario;
use serde::Serialize;

/// One run of the comparison.
#[derive(Debug, Clone, Serialize)]
pub struct CompareRun {
    pub planner: String,
    pub seed: u64,
    pub passed: bool,
    pub failed_criteria: Vec<String>,
    /// s
    pub time_to_target: Option<f64>,
    /// m
    pub cup_path_length: f64,
    /// rad
    pub joint_travel: f64,
    pub oscillations: usize,
    pub phases: usize,
    /// ms, mean wall time of a planning phase
    pub plan_ms_per_phase: f64,
}

/// Per-planner summary.
#[derive(Debug, Clone, Serialize)]
pub struct CompareSummary {
    pub planner: String,
    pub runs: usize,
    pub passed: usize,
    pub success_rate: f64,
    /// Means over the passing runs (s, m, rad).
    pub time_to_target: Option<f64>,
    pub cup_path_length: Option<f64>,
    pub joint_travel: Option<f64>,
    /// Total over all runs.
    pub oscillations: usize,
    /// ms, mean over all phases of all runs
    pub plan_ms_per_phase: f64,
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// The planners `compare` takes: those of a reach task.
pub const REACH_PLANNERS: [&str; 3] = ["progressive_ga", "vsga", "rrt_connect"];

/// Runs `sc` with each planner for each seed, one run per core at a time (each run is
/// deterministic; the order of results is planner then seed).
pub fn compare(
    model: &RobotModel,
    sc: &Scenario,
    planners: &[String],
    seeds: &[u64],
) -> (Vec<CompareRun>, Vec<CompareSummary>) {
    compare_with(model, sc, planners, seeds, &|_, _, _| {})
}

/// [`compare`], calling `on_run(run, finished, total)` as each run finishes (in whatever
/// order they finish).
pub fn compare_with(
    model: &RobotModel,
    sc: &Scenario,
    planners: &[String],
    seeds: &[u64],
    on_run: &(dyn Fn(&CompareRun, usize, usize) + Sync),
) -> (Vec<CompareRun>, Vec<CompareSummary>) {
    use rayon::prelude::*;
    let jobs: Vec<(String, u64)> = planners
        .iter()
        .flat_map(|p| seeds.iter().map(move |s| (p.clone(), *s)))
        .collect();
    let finished = std::sync::atomic::AtomicUsize::new(0);
    let runs: Vec<CompareRun> = jobs
        .par_iter()
        .with_max_len(1)
        .map(|(planner, seed)| {
            let mut s = sc.clone();
            s.task.planner = planner.clone();
            let r = run(
                model,
                &s,
                &RunOptions {
                    seed: Some(*seed),
                    ..RunOptions::default()
                },
            );
            let m = &r.metrics;
            let out = CompareRun {
                planner: planner.clone(),
                seed: *seed,
                passed: r.verdict.passed(),
                failed_criteria: r.verdict.failed_measured(),
                time_to_target: m.reach_time,
                cup_path_length: m.cup_path_length,
                joint_travel: m.joint_travel,
                oscillations: m.oscillations,
                phases: m.plan_times.len(),
                plan_ms_per_phase: mean(&m.plan_times).unwrap_or(0.0) * 1e3,
            };
            let n = finished.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
            on_run(&out, n, jobs.len());
            out
        })
        .collect();
    let summaries = planners
        .iter()
        .map(|p| {
            let rs: Vec<&CompareRun> = runs.iter().filter(|r| &r.planner == p).collect();
            let ok: Vec<&&CompareRun> = rs.iter().filter(|r| r.passed).collect();
            let total_phases: usize = rs.iter().map(|r| r.phases).sum();
            let plan_ms = if total_phases > 0 {
                rs.iter()
                    .map(|r| r.plan_ms_per_phase * r.phases as f64)
                    .sum::<f64>()
                    / total_phases as f64
            } else {
                0.0
            };
            CompareSummary {
                planner: p.clone(),
                runs: rs.len(),
                passed: ok.len(),
                success_rate: if rs.is_empty() {
                    0.0
                } else {
                    ok.len() as f64 / rs.len() as f64
                },
                time_to_target: mean(
                    &ok.iter()
                        .filter_map(|r| r.time_to_target)
                        .collect::<Vec<_>>(),
                ),
                cup_path_length: mean(&ok.iter().map(|r| r.cup_path_length).collect::<Vec<_>>()),
                joint_travel: mean(&ok.iter().map(|r| r.joint_travel).collect::<Vec<_>>()),
                oscillations: rs.iter().map(|r| r.oscillations).sum(),
                plan_ms_per_phase: plan_ms,
            }
        })
        .collect();
    (runs, summaries)
}

/// The summary as a table.
pub fn table(scenario: &str, summaries: &[CompareSummary]) -> String {
    let f = |v: Option<f64>, unit: &str| {
        v.map(|x| format!("{x:.2} {unit}"))
            .unwrap_or_else(|| "-".into())
    };
    let mut s = format!("scenario {scenario}\n");
    s += "| planner | runs | passed | success | time to target | cup path | joint travel | oscillations | plan time / phase |\n|---|---|---|---|---|---|---|---|---|\n";
    for m in summaries {
        s += &format!(
            "| {} | {} | {} | {:.0}% | {} | {} | {} | {} | {:.2} ms |\n",
            m.planner,
            m.runs,
            m.passed,
            m.success_rate * 100.0,
            f(m.time_to_target, "s"),
            f(m.cup_path_length.map(|x| x * 1e3), "mm"),
            f(m.joint_travel, "rad"),
            m.oscillations,
            m.plan_ms_per_phase
        );
    }
    s
}
