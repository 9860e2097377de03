//! Whether the paper's fuzzy rules R1–R3 do the work of the second grade (issue #18):
//! climb_wall_sudden_obstacle, physically, for seeds 0..=9, with three rule bases built from
//! the bundled file: the whole base (R1–R3 and our R4–R14), the paper's R1–R3 alone, and
//! ours alone (R1–R3 removed). Each run reports its verdict, its smallest clearance and how
//! often each rule fired. `cargo test --release --test compliance_rules -- --nocapture`
//! prints the table the README's "Paper claims" quotes.

use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use trilimb::model::RobotModel;
use trilimb::plan::compliance::RuleBase;
use trilimb::plan::Telemetry;
use trilimb::run::{run_observed, RunObserver, RunOptions, Snapshot};
use trilimb::scenario::Scenario;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

const SEEDS: [u64; 10] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9];
/// Where the bundled rule file's own rules (R4 on) begin.
const OURS: &str = "# Ours, completing the base";

/// The three rule files: (name, text).
fn rule_bases() -> Vec<(&'static str, String)> {
    let text = std::fs::read_to_string(root().join("models/compliance.toml")).unwrap();
    let ours = text.find(OURS).expect("marker in the rule file");
    let first_rule = text.find("[[rule]]").expect("a rule");
    vec![
        ("full", text.clone()),
        ("paper R1-R3 only", text[..ours].to_string()),
        (
            "ours only (no R1-R3)",
            format!("{}{}", &text[..first_rule], &text[ours..]),
        ),
    ]
}

/// Per rule: ticks it fired in and the sum of its strengths; the compliance ticks seen and
/// the largest bar torque (1/mm).
#[derive(Default)]
struct Firing {
    rules: BTreeMap<String, (usize, f64)>,
    ticks: usize,
    max_torque: f64,
}

impl RunObserver for Firing {
    fn start(
        &mut self,
        _: &RobotModel,
        _: &Scenario,
        _: &trilimb::run::WorldInfo,
        _: &Snapshot,
        _: u64,
    ) {
    }
    fn tick(&mut self, _: &RobotModel, tick: &Snapshot) {
        for t in &tick.output.report.telemetry {
            if let Telemetry::Compliance(c) = t {
                self.ticks += 1;
                self.max_torque = c.torque.iter().fold(self.max_torque, |a, &b| a.max(b));
                for (name, alpha) in &c.fired {
                    let e = self.rules.entry(name.clone()).or_default();
                    e.0 += 1;
                    e.1 += alpha;
                }
            }
        }
    }
    fn event(&mut self, _: &trilimb::run::Event) {}
    fn finish(&mut self, _: &trilimb::verdict::Verdict, _: &trilimb::verdict::Metrics, _: f64) {}
}

struct Outcome {
    passed: bool,
    min_clearance: f64,
    firing: Firing,
}

fn run_with(rules_file: &Path, seed: u64) -> Outcome {
    let mut sc =
        Scenario::load(&root().join("worlds/climb_wall_sudden_obstacle.toml")).expect("scenario");
    let m = RobotModel::load(&sc.model_path).unwrap();
    sc.task.compliance.as_mut().unwrap().rules = rules_file.display().to_string();
    let mut firing = Firing::default();
    let r = run_observed(
        &m,
        &sc,
        &RunOptions {
            seed: Some(seed),
            ..RunOptions::default()
        },
        &mut firing,
    );
    Outcome {
        passed: r.verdict.passed(),
        min_clearance: r.metrics.min_clearance,
        firing,
    }
}

/// Runs every (name, rules) variant for [`SEEDS`] and prints its row.
fn measure(variants: Vec<(&'static str, String)>) -> Vec<(&'static str, Vec<Outcome>)> {
    let dir = std::env::temp_dir().join(format!(
        "trilimb-rules-{}-{}",
        std::process::id(),
        variants.len()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let mut results = Vec::new();
    for (i, (name, text)) in variants.into_iter().enumerate() {
        let file = dir.join(format!("rules{i}.toml"));
        std::fs::write(&file, &text).unwrap();
        RuleBase::load(&file).expect("the variant parses");
        let outs: Vec<Outcome> = SEEDS.par_iter().map(|&s| run_with(&file, s)).collect();
        results.push((name, outs));
    }
    let _ = std::fs::remove_dir_all(&dir);
    println!("| rule base | passed | min clearance (mm, min-max) | compliance ticks / run | max bar torque (1/mm) | firings (ticks, strength sum) over the 10 runs |");
    println!("|---|---|---|---|---|---|");
    for (name, outs) in &results {
        let (lo, hi) = outs.iter().fold((f64::MAX, f64::MIN), |(a, b), o| {
            (a.min(o.min_clearance), b.max(o.min_clearance))
        });
        let ticks = outs.iter().map(|o| o.firing.ticks).sum::<usize>() as f64 / outs.len() as f64;
        let torque = outs.iter().map(|o| o.firing.max_torque).fold(0.0, f64::max);
        let fired: Vec<String> = totals(outs)
            .iter()
            .map(|(r, (n, s))| format!("{r}: {n}, {s:.1}"))
            .collect();
        println!(
            "| {name} | {}/{} | {:.1}-{:.1} | {ticks:.0} | {torque:.3} | {} |",
            passed(outs),
            outs.len(),
            lo * 1e3,
            hi * 1e3,
            fired.join("; ")
        );
    }
    results
}

fn passed(outs: &[Outcome]) -> usize {
    outs.iter().filter(|o| o.passed).count()
}

/// Per rule over the runs: (ticks fired, strength sum).
fn totals(outs: &[Outcome]) -> BTreeMap<String, (usize, f64)> {
    let mut total: BTreeMap<String, (usize, f64)> = BTreeMap::new();
    for o in outs {
        for (r, (n, s)) in &o.firing.rules {
            let e = total.entry(r.clone()).or_default();
            e.0 += n;
            e.1 += s;
        }
    }
    total
}

fn strength(outs: &[Outcome], keep: impl Fn(&str) -> bool) -> f64 {
    totals(outs)
        .iter()
        .filter(|(r, _)| keep(r))
        .map(|(_, (_, s))| s)
        .sum()
}

fn is_paper(rule: &str) -> bool {
    matches!(rule, "R1" | "R2" | "R3")
}

#[test]
fn the_papers_rules_barely_fire_and_the_avoidance_does_not_need_them() {
    let results = measure(rule_bases());
    let (full, paper, ours) = (&results[0].1, &results[1].1, &results[2].1);
    // Without R1-R3 every seed still passes, as with the whole base.
    assert_eq!(passed(full), SEEDS.len());
    assert_eq!(passed(ours), SEEDS.len());
    // R1 and R3 never fire; in the whole base our rules carry more than ten times R2's
    // strength; alone, the paper's rules fire with less than 1% of the whole base's.
    for (_, outs) in &results {
        let t = totals(outs);
        assert!(!t.contains_key("R1") && !t.contains_key("R3"), "{t:?}");
    }
    assert!(strength(full, |r| !is_paper(r)) > 10.0 * strength(full, is_paper));
    assert!(strength(paper, |_| true) < 0.01 * strength(full, |_| true));
}
