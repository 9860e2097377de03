//! The figures of a sweep, from its result lines (`sweep --json`): success rate with its
//! 95% Wilson interval against each randomised (or `--vary`'d) variable, binned, and the
//! failure reasons.

use super::plot::{Figure, Panel, Series, Style};
use crate::batch::sweep::{wilson, RunLine, CATEGORY_BINS};
use std::collections::BTreeMap;

/// Equal-width bins of a variable, the summary table's (a variable with no more distinct
/// values than this gets one bin per value).
pub const BINS: usize = CATEGORY_BINS;

/// A swept variable's axis label with its unit: the `[randomize]` draws by name, a
/// `--vary` key by its last part (`perception.latency` is a latency, in s).
pub fn axis_label(key: &str) -> String {
    let base = key.split('[').next().unwrap_or(key);
    let leaf = base.rsplit('.').next().unwrap_or(base);
    let unit = match leaf {
        "spawn_delay" | "perception_latency" | "latency" | "plan_budget" | "dt" | "duration"
        | "spawn" | "spawn_jitter" | "despawn" | "prediction_horizon" | "end_after_done"
        | "end_after_fail" | "replan_after" => "s",
        "position_offset" | "wall_offset" | "replan_distance" | "min_clearance" | "radius"
        | "length" | "tolerance" | "drift_limit" | "attach_tolerance" | "x" => "m",
        "velocity" => "m/s",
        "control_rate" => "Hz",
        "obstacle_scale" | "cup_limit_scale" | "drive_torque_scale" => "× nominal",
        "friction" | "floor_friction" => "coefficient",
        "mass" => "kg",
        "cpu_factor" => "× the calibration machine's planning time",
        _ => "as in the scenario file",
    };
    let axis = match key.rsplit_once('[') {
        Some((_, i)) => match i.trim_end_matches(']') {
            "0" => " x",
            "1" => " y",
            "2" => " z",
            _ => "",
        },
        None => "",
    };
    format!("{key}{axis} ({unit})")
}

/// Every numeric leaf of `drawn` (arrays by index: `position_offset[0]`).
fn variables(l: &RunLine) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    if let Some(o) = l.drawn.as_object() {
        for (k, v) in o {
            match v {
                serde_json::Value::Number(n) => out.extend(n.as_f64().map(|x| (k.clone(), x))),
                serde_json::Value::Array(a) => {
                    for (i, x) in a.iter().enumerate() {
                        if let Some(x) = x.as_f64() {
                            out.push((format!("{k}[{i}]"), x));
                        }
                    }
                }
                _ => {}
            }
        }
    }
    out
}

/// `varied`: the key a `--vary` sweep set, which gets one bin per value it was given.
fn success_panel(name: &str, runs: &[(f64, bool)], varied: bool) -> Panel {
    let mut values: Vec<f64> = runs.iter().map(|r| r.0).collect();
    values.sort_by(f64::total_cmp);
    values.dedup();
    // (centre, passed, total) per bin.
    let mut bins: Vec<(f64, u64, u64)> = Vec::new();
    if values.len() <= BINS || varied {
        for v in &values {
            let n = runs.iter().filter(|r| r.0 == *v).count() as u64;
            let k = runs.iter().filter(|r| r.0 == *v && r.1).count() as u64;
            bins.push((*v, k, n));
        }
    } else {
        let (lo, hi) = (values[0], values[values.len() - 1]);
        let w = (hi - lo) / BINS as f64;
        for b in 0..BINS {
            let (a, z) = (lo + b as f64 * w, lo + (b + 1) as f64 * w);
            let inside = |x: f64| x >= a && (x < z || (b == BINS - 1 && x <= z));
            let n = runs.iter().filter(|r| inside(r.0)).count() as u64;
            let k = runs.iter().filter(|r| inside(r.0) && r.1).count() as u64;
            if n > 0 {
                bins.push(((a + z) / 2.0, k, n));
            }
        }
    }
    let mut s = Series::new(
        "",
        bins.iter()
            .map(|(x, k, n)| (*x, 100.0 * *k as f64 / *n as f64))
            .collect(),
        Style::ErrorBars,
        0,
    );
    s.bars = bins
        .iter()
        .map(|(_, k, n)| {
            let (lo, hi) = wilson(*k, *n);
            (100.0 * lo, 100.0 * hi)
        })
        .collect();
    let per_bin: Vec<String> = bins.iter().map(|b| b.2.to_string()).collect();
    Panel {
        title: if bins.iter().all(|b| b.2 == bins[0].2) {
            format!("success, 95% Wilson interval ({} runs a bin)", bins[0].2)
        } else {
            format!(
                "success, 95% Wilson interval (runs: {})",
                per_bin.join(", ")
            )
        },
        x_label: axis_label(name),
        y_label: "success (%)".into(),
        series: vec![s],
        y_include: Some((0.0, 100.0)),
        ..Panel::default()
    }
}

/// The smallest robot–obstacle clearance of each run against a variable (mm).
fn clearance_panel(name: &str, runs: &[(f64, f64)]) -> Panel {
    Panel {
        title: "each run's smallest robot–obstacle clearance".into(),
        x_label: axis_label(name),
        y_label: "minimum clearance (mm)".into(),
        series: vec![Series::new(
            "",
            runs.iter().map(|(x, c)| (*x, c * 1e3)).collect(),
            Style::Points,
            2,
        )],
        y_include: Some((0.0, 0.0)),
        ..Panel::default()
    }
}

/// Success against each variable, and the failure reasons.
pub fn figures(lines: &[RunLine]) -> Vec<Figure> {
    // A varied sweep names each value's scenario `<name>@<key>=<value>`.
    let scenario = lines
        .first()
        .map(|l| l.scenario.split('@').next().unwrap_or(&l.scenario))
        .unwrap_or("sweep");
    let planner = lines.first().map(|l| l.planner.as_str()).unwrap_or("-");
    let mut per: BTreeMap<String, Vec<(f64, bool)>> = BTreeMap::new();
    for l in lines {
        for (k, v) in variables(l) {
            per.entry(k).or_default().push((v, l.passed));
        }
    }
    let n = lines.len() as u64;
    let k = lines.iter().filter(|l| l.passed).count() as u64;
    let (lo, hi) = wilson(k, n);
    let mut out = Vec::new();
    let mut panels: Vec<Panel> = Vec::new();
    for (name, runs) in per.iter().filter(|(_, v)| v.len() == lines.len()) {
        let varied = lines
            .iter()
            .any(|l| l.varied.as_ref().is_some_and(|v| &v.key == name));
        panels.push(success_panel(name, runs, varied));
        let cl: Vec<(f64, f64)> = lines
            .iter()
            .zip(runs)
            .filter_map(|(l, r)| l.min_clearance.map(|c| (r.0, c)))
            .collect();
        if !cl.is_empty() {
            panels.push(clearance_panel(name, &cl));
        }
    }
    if !panels.is_empty() {
        let columns = if panels.len() > 1 { 2 } else { 1 };
        out.push(Figure {
            name: "sweep_success".into(),
            title: format!(
                "{scenario} ({planner}): {k}/{n} = {:.1}% pass (95% {:.1}–{:.1}%)",
                100.0 * k as f64 / n.max(1) as f64,
                100.0 * lo,
                100.0 * hi
            ),
            panels,
            columns,
            panel_size: (560, 340),
        });
    }
    let mut reasons: BTreeMap<String, usize> = BTreeMap::new();
    for l in lines.iter().filter(|l| !l.passed) {
        if l.failed.is_empty() {
            *reasons.entry(l.status.clone()).or_default() += 1;
        }
        for f in &l.failed {
            *reasons.entry(f.clone()).or_default() += 1;
        }
    }
    let mut reasons: Vec<(String, usize)> = reasons.into_iter().collect();
    reasons.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    out.push(Figure {
        name: "sweep_failures".into(),
        title: format!(
            "{scenario} ({planner}): failure reasons, {} of {n} runs failed",
            n - k
        ),
        panels: vec![Panel {
            title: "failed criterion (a run may fail several)".into(),
            x_label: String::new(),
            y_label: "runs".into(),
            series: vec![Series::new(
                "",
                reasons
                    .iter()
                    .enumerate()
                    .map(|(i, r)| (i as f64, r.1 as f64))
                    .collect(),
                Style::Bars,
                1,
            )],
            x_names: reasons.iter().map(|r| r.0.clone()).collect(),
            y_include: Some((0.0, 1.0)),
            integer_y: true,
            note: reasons
                .is_empty()
                .then(|| format!("no failures: all {n} runs passed")),
            ..Panel::default()
        }],
        columns: 1,
        panel_size: (800, 380),
    });
    out
}
