//! Each bundled scenario, run as a test: its own criteria must hold.

use std::path::Path;
use trilimb::model::RobotModel;
use trilimb::runner::{run, RunOptions};
use trilimb::scenario::Scenario;

fn run_bundled(name: &str) -> trilimb::runner::RunResult {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(format!("{name}.toml"));
    let sc = Scenario::load(&path).expect("bundled scenario loads");
    let model = RobotModel::load(&sc.model_path).expect("bundled model loads");
    run(&model, &sc, &RunOptions::default())
}

fn assert_passes(r: &trilimb::runner::RunResult) {
    let failed: Vec<String> = r
        .verdict
        .criteria
        .iter()
        .filter(|c| !c.passed)
        .map(|c| format!("{}: {} (expected {})", c.name, c.measured, c.expected))
        .collect();
    assert!(r.verdict.passed(), "criteria failed: {failed:?}");
}

#[test]
fn stand_holds_still_for_ten_seconds() {
    let r = run_bundled("stand");
    assert_passes(&r);
    assert!(r.metrics.max_body_drift < 0.001);
    assert!(r.metrics.cups_lost.is_empty());
}

#[test]
fn same_scenario_and_seed_give_identical_joint_trajectories() {
    // step_floor exercises cups letting go and gripping, brakes and swings.
    let a = run_bundled("step_floor");
    let b = run_bundled("step_floor");
    assert_eq!(a.events, b.events);
    assert_eq!(a.trajectory.len(), b.trajectory.len());
    for (x, y) in a.trajectory.iter().zip(&b.trajectory) {
        let xb: Vec<u64> = x.iter().map(|v| v.to_bits()).collect();
        let yb: Vec<u64> = y.iter().map(|v| v.to_bits()).collect();
        assert_eq!(xb, yb);
    }
}

#[test]
fn obstacles_spawn_and_vanish_on_schedule() {
    let r = run_bundled("obstacle_schedule");
    assert_passes(&r);
    let spawned = r
        .events
        .iter()
        .filter(|e| matches!(e.kind, trilimb::sim::EventKind::ObstacleSpawned { .. }))
        .count();
    let gone = r
        .events
        .iter()
        .filter(|e| matches!(e.kind, trilimb::sim::EventKind::ObstacleDespawned { .. }))
        .count();
    let seen = r
        .events
        .iter()
        .filter(|e| matches!(e.kind, trilimb::sim::EventKind::ObstaclePerceived { .. }))
        .count();
    assert_eq!((spawned, gone, seen), (3, 3, 3));
}

#[test]
fn overload_strike_breaks_a_cup_and_reports_the_force() {
    let r = run_bundled("overload");
    assert_passes(&r);
    let (_, _, load, _) = &r.metrics.cups_lost[0];
    assert!(*load > 60.0, "breaking load {load}");
}

#[test]
fn unbalanced_step_peels_a_cup() {
    let r = run_bundled("step_floor_unbalanced");
    assert_passes(&r);
    assert!(
        r.metrics.cups_lost.iter().any(|l| l.1 == "peel moment"),
        "{:?}",
        r.metrics.cups_lost
    );
}

#[test]
fn balanced_step_along_the_floor_reattaches_the_cup() {
    let r = run_bundled("step_floor");
    assert_passes(&r);
    let attached = r
        .events
        .iter()
        .filter(
            |e| matches!(&e.kind, trilimb::sim::EventKind::CupAttached { limb, .. } if limb == "a"),
        )
        .count();
    assert_eq!(attached, 1, "cup a re-attached once");
}

#[test]
fn a_script_with_an_unreachable_swing_is_infeasible_and_fails() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/step_floor.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("by = [0.0, 0.06, 0.0]", "by = [0.5, 0.0, 0.0]");
    let sc = Scenario::parse(&path, text).unwrap();
    let model = RobotModel::load(&sc.model_path).unwrap();
    let r = run(&model, &sc, &RunOptions::default());
    let planned = r.events.iter().find_map(|e| match &e.kind {
        trilimb::sim::EventKind::Planned { status, detail, .. } => {
            Some((status.clone(), detail.clone()))
        }
        _ => None,
    });
    let (status, detail) = planned.expect("the planner reported");
    assert_eq!(status, "infeasible");
    assert!(detail.contains("leg a cannot reach"), "{detail}");
    assert!(!r.verdict.passed());
    let c = r
        .verdict
        .criteria
        .iter()
        .find(|c| c.name == "task_complete")
        .unwrap();
    assert!(!c.passed && c.measured.contains("infeasible"), "{c:?}");
}

#[test]
fn progressive_ga_puts_cup_a_on_a_point_in_free_space() {
    let r = run_bundled("reach_static");
    assert_passes(&r);
    assert!(r.metrics.reach_distance <= 0.005);
    let phases = r.events.iter().filter(|e| matches!(&e.kind, trilimb::sim::EventKind::Phase { label } if label.starts_with("GA phase"))).count();
    assert!(phases >= 2, "planned in {phases} phases");
}

#[test]
fn vsga_reaches_past_an_obstacle_that_appears_on_the_way() {
    let r = run_bundled("reach_dynamic");
    assert_passes(&r);
    assert!(r.metrics.min_clearance > 0.0 && r.metrics.min_clearance.is_finite());
}

#[test]
fn the_plain_progressive_ga_does_not_avoid_the_obstacle() {
    // What our bench shows for the paper's claim: the plain GA (eq. 4) ignores the obstacle.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/reach_dynamic.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("planner = \"vsga\"", "planner = \"progressive_ga\"");
    let sc = Scenario::parse(&path, text).unwrap();
    let model = RobotModel::load(&sc.model_path).unwrap();
    let r = run(&model, &sc, &RunOptions::default());
    assert!(!r.verdict.passed());
}

#[test]
fn vsga_passes_both_method_a_scenarios_for_ten_seeds() {
    for name in ["reach_static", "reach_dynamic"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("worlds")
            .join(format!("{name}.toml"));
        let sc = Scenario::load(&path).unwrap();
        let model = RobotModel::load(&sc.model_path).unwrap();
        let seeds: Vec<u64> = (0..10).collect();
        let (runs, _) =
            trilimb::batch::compare::compare(&model, &sc, &["vsga".to_string()], &seeds);
        let failed: Vec<(u64, &Vec<String>)> = runs
            .iter()
            .filter(|r| !r.passed)
            .map(|r| (r.seed, &r.failed_criteria))
            .collect();
        assert!(failed.is_empty(), "{name}: {failed:?}");
    }
}
