//! `trilimb compare`: one reach scenario under several planners and seeds, side by side,
//! physically (the whole run) or on the model alone (`--kinematic`,
//! [`super::kinematic`]). A planner is named as a [`Variant`]: a reach planner, or the
//! variable-structure GA with some of its rules switched off (the ablations of the
//! paper's four rules).

use super::kinematic::run_kinematic;
use super::sweep::wilson;
use crate::model::RobotModel;
use crate::plan::progressive_ga::VsRule;
use crate::plan::PlanEvent;
use crate::run::{run, EventKind, RunOptions};
use crate::scenario::Scenario;
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

mod variants;
pub use variants::{variant, variant_names, Variant};

/// One run of the comparison.
#[derive(Debug, Clone, Serialize)]
pub struct CompareRun {
    pub planner: String,
    pub seed: u64,
    /// `physical` or `kinematic`.
    pub mode: &'static str,
    pub passed: bool,
    pub failed_criteria: Vec<String>,
    /// s
    pub time_to_target: Option<f64>,
    /// m
    pub cup_path_length: f64,
    /// rad
    pub joint_travel: f64,
    /// m, the smallest robot–obstacle clearance (None: no obstacle)
    pub min_clearance: Option<f64>,
    /// Phases in which the oscillation test fired.
    pub oscillations: usize,
    /// Per rule: generations in which it acted, summed over the run.
    pub rule_generations: BTreeMap<String, usize>,
    /// Per rule: phases in which it acted at least once.
    pub rule_phases: BTreeMap<String, usize>,
    /// m: the cup's distance to the target at the start of each GA phase.
    pub phase_distances: Vec<f64>,
    pub phases: usize,
    /// Individuals the GA phases evaluated, summed over the run (the search's cost).
    pub evaluations: usize,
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
    /// 95% Wilson interval of the success rate.
    pub success_low: f64,
    pub success_high: f64,
    /// Means over the passing runs (s, m, rad).
    pub time_to_target: Option<f64>,
    /// s: median time to target over the passing runs, with its 95% interval
    /// ([`median_interval`]): [low, median, high].
    pub time_to_target_median: Option<[f64; 3]>,
    /// m: median over all runs of the last GA phase's distance to the target, with its 95%
    /// interval: [low, median, high].
    pub final_distance_median: Option<[f64; 3]>,
    /// Mean individuals evaluated per GA phase (equal for every GA variant: the budget).
    pub evaluations_per_phase: f64,
    pub cup_path_length: Option<f64>,
    pub joint_travel: Option<f64>,
    /// Total over all runs, and runs with at least one.
    pub oscillations: usize,
    pub runs_oscillating: usize,
    /// Per rule: generations it acted in, mean per run.
    pub rule_generations_per_run: BTreeMap<String, f64>,
    /// Mean over all runs: phases planned, and the last phase's distance (m).
    pub phases_per_run: f64,
    pub final_distance: Option<f64>,
    /// ms, mean over all phases of all runs
    pub plan_ms_per_phase: f64,
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// The median of `v` with a distribution-free 95% interval: `[low, median, high]`, low and
/// high the order statistics of ranks n/2 ∓ 0.98·√n (the normal approximation to the
/// binomial(n, ½) law of how many values fall below the true median), clamped to the sample.
/// None for an empty sample.
pub fn median_interval(v: &[f64]) -> Option<[f64; 3]> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    let med = if n % 2 == 1 {
        s[n / 2]
    } else {
        (s[n / 2 - 1] + s[n / 2]) / 2.0
    };
    let half = 0.98 * (n as f64).sqrt();
    let lo = ((n as f64 / 2.0 - half).floor().max(1.0) as usize).min(n) - 1;
    let hi = ((n as f64 / 2.0 + 1.0 + half).ceil() as usize).clamp(1, n) - 1;
    Some([s[lo], med, s[hi]])
}

/// What a run's planner events say: oscillations, rule counts, the phase distances.
fn from_events<'a>(events: impl Iterator<Item = &'a PlanEvent>, r: &mut CompareRun) {
    for e in events {
        match e {
            PlanEvent::Oscillation { .. } => r.oscillations += 1,
            PlanEvent::RuleActed {
                rule, generations, ..
            } => {
                *r.rule_generations.entry(rule.name().into()).or_default() += generations;
                *r.rule_phases.entry(rule.name().into()).or_default() += 1;
            }
            PlanEvent::GaPhase {
                distance,
                evaluations,
                ..
            } => {
                r.phase_distances.push(*distance);
                r.evaluations += evaluations;
            }
            _ => {}
        }
    }
}

/// How `compare` runs.
#[derive(Debug, Clone)]
pub struct CompareOptions {
    /// On the model alone ([`super::kinematic`]).
    pub kinematic: bool,
    /// Factor on the cups' holding limits (pull-off, shear, peel), so that stance-cup
    /// physics does not decide a physical comparison; 1: the model's own.
    pub cup_limit_scale: f64,
    /// Raised (SIGINT, SIGTERM) to stop: no run starts after it, a physical run going on
    /// ends as interrupted, and only the runs that finished are returned.
    pub stop: Option<Arc<AtomicBool>>,
}

impl CompareOptions {
    fn stopped(&self) -> bool {
        self.stop.as_ref().is_some_and(|f| f.load(Ordering::SeqCst))
    }
}

impl Default for CompareOptions {
    fn default() -> Self {
        CompareOptions {
            kinematic: false,
            cup_limit_scale: 1.0,
            stop: None,
        }
    }
}

/// Runs `sc` physically with each variant for each seed (see [`compare_with`]); a variant
/// the scenario cannot take gives no runs.
pub fn compare(
    model: &RobotModel,
    sc: &Scenario,
    planners: &[String],
    seeds: &[u64],
) -> (Vec<CompareRun>, Vec<CompareSummary>) {
    compare_with(
        model,
        sc,
        planners,
        seeds,
        CompareOptions::default(),
        &|_, _, _| {},
    )
    .unwrap_or_default()
}

/// Runs `sc` with each variant for each seed, one run per core at a time (each run is
/// deterministic; the order of results is variant then seed), calling `on_run(run,
/// finished, total)` as each run finishes (in whatever order they finish). With
/// `opts.stop` raised, runs not started are left out and a physical run going on ends
/// early and is left out too: the results are the runs that finished. Err: a variant the
/// scenario cannot take.
pub fn compare_with(
    model: &RobotModel,
    sc: &Scenario,
    planners: &[String],
    seeds: &[u64],
    opts: CompareOptions,
    on_run: &(dyn Fn(&CompareRun, usize, usize) + Sync),
) -> Result<(Vec<CompareRun>, Vec<CompareSummary>), String> {
    use rayon::prelude::*;
    let kinematic = opts.kinematic;
    let mut scaled = model.clone();
    scaled.cup.pull_off *= opts.cup_limit_scale;
    scaled.cup.shear *= opts.cup_limit_scale;
    scaled.cup.peel *= opts.cup_limit_scale;
    let model = &scaled;
    let mut setups = Vec::new();
    for p in planners {
        let v = variant(p).ok_or_else(|| {
            format!(
                "unknown planner '{p}' (available: {})",
                variant_names().join(", ")
            )
        })?;
        let cfg = v.config(sc).map_err(|e| e.to_string())?;
        let scenario = if kinematic {
            sc.clone()
        } else {
            v.scenario(sc).map_err(|e| e.to_string())?
        };
        setups.push((p.clone(), cfg, scenario));
    }
    let jobs: Vec<(usize, u64)> = (0..setups.len())
        .flat_map(|i| seeds.iter().map(move |s| (i, *s)))
        .collect();
    let finished = std::sync::atomic::AtomicUsize::new(0);
    let runs: Result<Vec<Option<CompareRun>>, String> = jobs
        .par_iter()
        .with_max_len(1)
        .map(|&(i, seed)| {
            if opts.stopped() {
                return Ok(None);
            }
            let (name, cfg, s) = &setups[i];
            let mut out = CompareRun {
                planner: name.clone(),
                seed,
                mode: if kinematic { "kinematic" } else { "physical" },
                passed: false,
                failed_criteria: Vec::new(),
                time_to_target: None,
                cup_path_length: 0.0,
                joint_travel: 0.0,
                min_clearance: None,
                oscillations: 0,
                rule_generations: BTreeMap::new(),
                rule_phases: BTreeMap::new(),
                phase_distances: Vec::new(),
                phases: 0,
                evaluations: 0,
                plan_ms_per_phase: 0.0,
            };
            if kinematic {
                let k = run_kinematic(model, s, cfg, seed)?;
                out.passed = k.passed;
                out.failed_criteria = k.failure.into_iter().collect();
                out.time_to_target = k.reach_time;
                out.cup_path_length = k.cup_path_length;
                out.joint_travel = k.joint_travel;
                out.min_clearance = k.min_clearance.is_finite().then_some(k.min_clearance);
                out.phases = k.plan_times.len();
                out.plan_ms_per_phase = mean(&k.plan_times).unwrap_or(0.0) * 1e3;
                from_events(k.events.iter().map(|(_, e)| e), &mut out);
            } else {
                let r = run(
                    model,
                    s,
                    &RunOptions {
                        seed: Some(seed),
                        stop: opts.stop.clone(),
                        ..RunOptions::default()
                    },
                );
                if r.verdict.status == crate::verdict::Status::Interrupted {
                    // Cut short: it says nothing about the planner.
                    return Ok(None);
                }
                let m = &r.metrics;
                out.passed = r.verdict.passed();
                out.failed_criteria = r.verdict.failed_measured();
                out.time_to_target = m.reach_time;
                out.cup_path_length = m.cup_path_length;
                out.joint_travel = m.joint_travel;
                out.min_clearance = m.min_clearance.is_finite().then_some(m.min_clearance);
                out.phases = m.plan_times.len();
                out.plan_ms_per_phase = mean(&m.plan_times).unwrap_or(0.0) * 1e3;
                from_events(
                    r.events.iter().filter_map(|e| match &e.kind {
                        EventKind::Plan(p) => Some(p),
                        _ => None,
                    }),
                    &mut out,
                );
            }
            let n = finished.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
            on_run(&out, n, jobs.len());
            Ok(Some(out))
        })
        .collect();
    let runs: Vec<CompareRun> = runs?.into_iter().flatten().collect();
    let summaries = planners.iter().map(|p| summary(p, &runs)).collect();
    Ok((runs, summaries))
}

fn summary(p: &str, runs: &[CompareRun]) -> CompareSummary {
    let rs: Vec<&CompareRun> = runs.iter().filter(|r| r.planner == p).collect();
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
    let (lo, hi) = wilson(ok.len() as u64, rs.len() as u64);
    let n = rs.len().max(1) as f64;
    let rule_generations_per_run = VsRule::ALL
        .iter()
        .map(|r| {
            let total: usize = rs
                .iter()
                .filter_map(|x| x.rule_generations.get(r.name()))
                .sum();
            (r.name().to_string(), total as f64 / n)
        })
        .collect();
    CompareSummary {
        planner: p.to_string(),
        runs: rs.len(),
        passed: ok.len(),
        success_rate: if rs.is_empty() {
            0.0
        } else {
            ok.len() as f64 / rs.len() as f64
        },
        success_low: lo,
        success_high: hi,
        time_to_target: mean(
            &ok.iter()
                .filter_map(|r| r.time_to_target)
                .collect::<Vec<_>>(),
        ),
        time_to_target_median: median_interval(
            &ok.iter()
                .filter_map(|r| r.time_to_target)
                .collect::<Vec<_>>(),
        ),
        final_distance_median: median_interval(
            &rs.iter()
                .filter_map(|r| r.phase_distances.last().copied())
                .collect::<Vec<_>>(),
        ),
        evaluations_per_phase: {
            let ph: usize = rs.iter().map(|r| r.phase_distances.len()).sum();
            rs.iter().map(|r| r.evaluations).sum::<usize>() as f64 / ph.max(1) as f64
        },
        cup_path_length: mean(&ok.iter().map(|r| r.cup_path_length).collect::<Vec<_>>()),
        joint_travel: mean(&ok.iter().map(|r| r.joint_travel).collect::<Vec<_>>()),
        oscillations: rs.iter().map(|r| r.oscillations).sum(),
        runs_oscillating: rs.iter().filter(|r| r.oscillations > 0).count(),
        rule_generations_per_run,
        phases_per_run: rs.iter().map(|r| r.phases as f64).sum::<f64>() / n,
        final_distance: mean(
            &rs.iter()
                .filter_map(|r| r.phase_distances.last().copied())
                .collect::<Vec<_>>(),
        ),
        plan_ms_per_phase: plan_ms,
    }
}

/// The summary as a table.
pub fn table(scenario: &str, summaries: &[CompareSummary]) -> String {
    let f = |v: Option<f64>, unit: &str| {
        v.map(|x| format!("{x:.2} {unit}"))
            .unwrap_or_else(|| "-".into())
    };
    // median [low–high], scaled by `k`
    let mi = |v: Option<[f64; 3]>, k: f64, unit: &str| {
        v.map(|[lo, m, hi]| format!("{:.1} {unit} [{:.1}–{:.1}]", m * k, lo * k, hi * k))
            .unwrap_or_else(|| "-".into())
    };
    let mut s = format!("scenario {scenario}\n");
    s += "| planner | runs | passed | success (95% Wilson) | median time to target [95%] | cup path | oscillating runs | oscillations / run | rule generations / run (abandon, expectation, repopulate, adaptive) | median last phase distance [95%] | evaluations / phase | plan time / phase |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for m in summaries {
        let rg = |r: VsRule| {
            m.rule_generations_per_run
                .get(r.name())
                .copied()
                .unwrap_or(0.0)
        };
        s += &format!(
            "| {} | {} | {} | {:.1}% ({:.1}–{:.1}%) | {} | {} | {} | {:.2} | {:.1}, {:.1}, {:.1}, {:.1} | {} | {:.0} | {:.2} ms |\n",
            m.planner,
            m.runs,
            m.passed,
            m.success_rate * 100.0,
            m.success_low * 100.0,
            m.success_high * 100.0,
            mi(m.time_to_target_median, 1.0, "s"),
            f(m.cup_path_length.map(|x| x * 1e3), "mm"),
            m.runs_oscillating,
            m.oscillations as f64 / m.runs.max(1) as f64,
            rg(VsRule::AbandonElitism),
            rg(VsRule::ExpectationSelection),
            rg(VsRule::Repopulate),
            rg(VsRule::AdaptiveRates),
            mi(m.final_distance_median, 1e3, "mm"),
            m.evaluations_per_phase,
            m.plan_ms_per_phase
        );
    }
    s
}
