//! The report of a sweep's run lines: the success rate with its Wilson 95% interval,
//! failure reasons by count, success by drawn value, and the distributions of time to goal
//! and minimum clearance. `sweep` and `merge` print it; the run lines carry all it needs.

use super::sweep::RunLine;
use std::collections::BTreeMap;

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
/// truth value (`moving=true`) as it is, a `--vary` key per value (`planning.cpu_factor =
/// 10`), each other number in [`CATEGORY_BINS`] equal-width bins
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
        // A `--vary` key: one entry per value it was given, in order.
        if lines
            .iter()
            .any(|l| l.varied.as_ref().is_some_and(|x| x.key == key))
        {
            let mut values: Vec<f64> = v.iter().map(|r| r.0).collect();
            values.sort_by(f64::total_cmp);
            values.dedup();
            for x in values {
                let n = v.iter().filter(|r| r.0 == x).count() as u64;
                let k = v.iter().filter(|r| r.0 == x && r.1).count() as u64;
                out.push((format!("{key} = {x}"), (k, n)));
            }
            continue;
        }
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
    dist(
        &mut s,
        "planning latency, median of each run",
        "ms",
        1e3,
        lines
            .iter()
            .filter_map(|l| l.planning_latency.map(|p| p[0]))
            .collect(),
    );
    dist(
        &mut s,
        "planning latency, largest of each run",
        "ms",
        1e3,
        lines
            .iter()
            .filter_map(|l| l.planning_latency.map(|p| p[1]))
            .collect(),
    );
    let logs: Vec<&str> = lines.iter().filter_map(|l| l.log.as_deref()).collect();
    if !logs.is_empty() {
        let _ = writeln!(s, "  logs: {}", logs.join(" "));
    }
    s
}
