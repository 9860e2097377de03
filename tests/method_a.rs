//! Method A against the paper's claims (issue #18): the local-optimum trap, the kinematic
//! mode of `compare`, the ablation variants and their scenario files.

use std::path::PathBuf;
use trilimb::batch::compare::{compare_with, variant, CompareOptions, CompareRun};
use trilimb::batch::kinematic::run_kinematic;
use trilimb::model::RobotModel;
use trilimb::plan::config::PlannerConfig;
use trilimb::plan::PlanEvent;
use trilimb::scenario::Scenario;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn load(name: &str) -> (RobotModel, Scenario) {
    let sc = Scenario::load(&root().join("worlds").join(format!("{name}.toml"))).unwrap();
    let m = RobotModel::load(&sc.model_path).unwrap();
    (m, sc)
}

fn kinematic(name: &str, planners: &[&str], seeds: &[u64]) -> Vec<CompareRun> {
    let (m, sc) = load(name);
    let planners: Vec<String> = planners.iter().map(|s| s.to_string()).collect();
    compare_with(
        &m,
        &sc,
        &planners,
        seeds,
        CompareOptions {
            kinematic: true,
            ..CompareOptions::default()
        },
        &|_, _, _| {},
    )
    .unwrap()
    .0
}

const SEEDS: [u64; 10] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9];

#[test]
fn the_trap_stops_the_plain_ga_at_the_plate_where_it_oscillates() {
    // The paper's "oscillation at a local pole" (Figs. 5-6): on reach_trap the plain GA
    // never reaches the target; its distance stops falling at the plate (the last phases
    // within 5 mm of each other, at 70-90 mm), and the oscillation test fires in every run.
    for r in kinematic("reach_trap", &["progressive_ga"], &SEEDS) {
        assert!(!r.passed, "seed {}", r.seed);
        assert!(r.oscillations > 0, "seed {}", r.seed);
        let d = &r.phase_distances;
        let last: Vec<f64> = d[d.len() - 5..].to_vec();
        let (lo, hi) = last
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        assert!(hi - lo < 0.005, "seed {}: {last:?}", r.seed);
        assert!((0.07..0.09).contains(&lo), "seed {}: {last:?}", r.seed);
    }
}

#[test]
fn the_vsga_does_not_escape_the_trap_either() {
    // The paper claims the variable-structure GA escapes the local pole; on reach_trap it
    // does not (README, "Paper claims"): no seed reaches the target, though every rule
    // acts, and the search ends no nearer than the plain GA's stall at the plate.
    let runs = kinematic("reach_trap", &["vsga"], &SEEDS);
    for r in &runs {
        assert!(!r.passed, "seed {}", r.seed);
        assert!(*r.phase_distances.last().unwrap() > 0.07, "seed {}", r.seed);
    }
    for rule in [
        "abandon_elitism",
        "expectation_selection",
        "repopulate",
        "adaptive_pc_pm",
    ] {
        let n: usize = runs
            .iter()
            .filter_map(|r| r.rule_generations.get(rule))
            .sum();
        assert!(n > 0, "{rule} never acted");
    }
}

#[test]
fn the_trap_is_a_local_optimum_not_a_dead_end() {
    // A way past the plate exists: RRT-Connect over the same checker finds it in most seeds.
    let runs = kinematic("reach_trap", &["rrt_connect"], &SEEDS);
    let passed = runs.iter().filter(|r| r.passed).count();
    assert!(passed >= 7, "{passed} of 10");
}

#[test]
fn without_the_plate_both_gas_reach_the_trap_target() {
    // The trap's target itself is easy: with the plate gone both GAs reach it.
    let (m, sc) = load("reach_trap");
    let text = sc.text.replace("spawn = 3.5", "spawn = 3.5\ndespawn = 3.6");
    let sc = Scenario::parse(&sc.path, text).unwrap();
    for p in ["progressive_ga", "vsga"] {
        let cfg = variant(p).unwrap().config(&sc).unwrap();
        for seed in 0..5 {
            let r = run_kinematic(&m, &sc, &cfg, seed).unwrap();
            assert!(r.passed, "{p} seed {seed}: {:?}", r.failure);
        }
    }
}

#[test]
fn a_kinematic_run_is_deterministic_and_records_the_phase_distances() {
    let (m, sc) = load("reach_dynamic");
    let cfg = PlannerConfig::of(&sc).unwrap();
    let a = run_kinematic(&m, &sc, &cfg, 3).unwrap();
    let b = run_kinematic(&m, &sc, &cfg, 3).unwrap();
    assert_eq!(a.events, b.events);
    assert_eq!(a.reach_time, b.reach_time);
    let phases = a
        .events
        .iter()
        .filter(|(_, e)| matches!(e, PlanEvent::GaPhase { .. }))
        .count();
    assert!(phases >= 2);
    // The ball is known before the reach ends: a re-plan with it.
    assert!(a.passed, "{:?}", a.failure);
    assert!(a.min_clearance > 0.0 && a.min_clearance.is_finite());
}

#[test]
fn a_variant_runs_physically_with_its_rules_written_into_the_scenario() {
    // vsga-no-rules as a scenario file: the runner's planner config has every rule off.
    let (_, sc) = load("reach_dynamic");
    let v = variant("vsga-no-rules").unwrap();
    let s = v.scenario(&sc).unwrap();
    let cfg = PlannerConfig::of(&s).unwrap();
    assert!(!cfg.vsga.abandon_elitism && !cfg.vsga.expectation_selection);
    assert!(!cfg.vsga.repopulate && !cfg.vsga.adaptive && cfg.vsga.fitness_eq5);
    let f4 = variant("vsga-rules-only-fitness4")
        .unwrap()
        .scenario(&sc)
        .unwrap();
    let cfg = PlannerConfig::of(&f4).unwrap();
    assert!(cfg.vsga.repopulate && !cfg.vsga.fitness_eq5);
    // A scenario's own [task.vsga] values stay.
    let (_, climb) = load("climb_wall_sudden_obstacle");
    let s = variant("vsga-no-abandon")
        .unwrap()
        .scenario(&climb)
        .unwrap();
    let cfg = PlannerConfig::of(&s).unwrap();
    assert_eq!(cfg.vsga.clearance, 0.01);
    assert!(!cfg.vsga.abandon_elitism);
    assert!(variant("vsga-no-such-rule").is_none());
}

#[test]
fn rule_counts_come_only_from_rules_that_are_on() {
    let runs = kinematic(
        "reach_dynamic",
        &["progressive_ga", "vsga-no-repopulate"],
        &[1],
    );
    let plain = &runs[0];
    assert!(
        plain.rule_generations.is_empty(),
        "{:?}",
        plain.rule_generations
    );
    // The same evaluation budget in every phase of both: 50 x (30 + 1).
    for r in &runs {
        assert_eq!(
            r.evaluations,
            r.phase_distances.len() * 50 * 31,
            "{}",
            r.planner
        );
        assert!(!r.phase_distances.is_empty());
    }
    let no_repop = &runs[1];
    assert!(!no_repop.rule_generations.contains_key("repopulate"));
    assert!(no_repop.rule_generations["expectation_selection"] > 0);
}

#[test]
fn the_median_interval_is_the_order_statistics_of_the_binomial_law() {
    use trilimb::batch::compare::median_interval;
    // n = 100: the median's 95% interval runs from the 40th to the 61st value (the exact
    // binomial(100, 1/2) interval).
    let v: Vec<f64> = (1..=100).rev().map(|i| i as f64).collect();
    assert_eq!(median_interval(&v), Some([40.0, 50.5, 61.0]));
    // A few values: the interval is the whole sample.
    assert_eq!(median_interval(&[3.0, 1.0, 2.0]), Some([1.0, 2.0, 3.0]));
    assert_eq!(median_interval(&[]), None);
}

#[test]
fn compare_kinematic_names_ablations_on_the_command_line_and_writes_the_traces() {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_trilimb"))
        .current_dir(root())
        .args([
            "compare",
            "worlds/reach_dynamic.toml",
            "--kinematic",
            "--planners",
            "vsga-no-abandon,vsga-rules-only-fitness4",
            "--seeds",
            "2",
            "--json",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["mode"], "kinematic");
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    for r in runs {
        assert_eq!(r["mode"], "kinematic");
        let d = r["phase_distances"].as_array().unwrap();
        assert!(d.len() >= 2, "{r}");
        assert_eq!(r["evaluations"].as_u64().unwrap(), d.len() as u64 * 50 * 31);
    }
    // No abandoning without rule 1; rule 2 acted in the fitness-4 variant.
    assert!(runs[0]["rule_generations"].get("abandon_elitism").is_none());
    assert!(runs[1]["rule_generations"]["expectation_selection"].as_u64() > Some(0));
    // An unknown variant is bad input.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_trilimb"))
        .current_dir(root())
        .args([
            "compare",
            "worlds/reach_dynamic.toml",
            "--planners",
            "vsga-no-such",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}
