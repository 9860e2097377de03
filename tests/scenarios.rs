//! Each bundled scenario, run as a test: its own criteria must hold.

use std::path::Path;
use trilimb::model::RobotModel;
use trilimb::plan::{PlanEvent, Status as PlanStatus};
use trilimb::run::{run, EventKind, RunOptions};
use trilimb::scenario::Scenario;
use trilimb::sim::SimEvent;
use trilimb::verdict::Status;

fn run_bundled(name: &str) -> trilimb::run::RunResult {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(format!("{name}.toml"));
    let sc = Scenario::load(&path).expect("bundled scenario loads");
    let model = RobotModel::load(&sc.model_path).expect("bundled model loads");
    run(&model, &sc, &RunOptions::default())
}

fn assert_passes(r: &trilimb::run::RunResult) {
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
        .filter(|e| matches!(e.kind, EventKind::Sim(SimEvent::ObstacleSpawned { .. })))
        .count();
    let gone = r
        .events
        .iter()
        .filter(|e| matches!(e.kind, EventKind::Sim(SimEvent::ObstacleDespawned { .. })))
        .count();
    let seen = r
        .events
        .iter()
        .filter(|e| matches!(e.kind, EventKind::ObstaclePerceived { .. }))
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
            |e| matches!(&e.kind, EventKind::Sim(SimEvent::CupAttached { limb, .. }) if limb == "a"),
        )
        .count();
    assert_eq!(attached, 1, "cup a re-attached once");
}

#[test]
fn a_script_with_an_unreachable_swing_is_infeasible_and_stops_before_the_robot_moves() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/step_floor.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("by = [0.0, 0.06, 0.0]", "by = [0.5, 0.0, 0.0]");
    let sc = Scenario::parse(&path, text).unwrap();
    let model = RobotModel::load(&sc.model_path).unwrap();
    let r = run(&model, &sc, &RunOptions::default());
    let planned = r.events.iter().find_map(|e| match &e.kind {
        EventKind::Planned { status, detail, .. } => Some((*status, detail.clone())),
        _ => None,
    });
    let (status, detail) = planned.expect("the planner reported");
    assert_eq!(status, PlanStatus::Infeasible);
    // The message is for people: no Rust structs in it.
    assert!(!detail.contains('{'), "{detail}");
    // The run stopped before the robot moved: no physics step, verdict infeasible.
    assert_eq!(r.verdict.status, Status::Infeasible);
    assert_eq!(r.steps, 0);
    assert!(!r
        .events
        .iter()
        .any(|e| matches!(&e.kind, EventKind::Sim(SimEvent::CupReleased { .. }))));
}

#[test]
fn progressive_ga_puts_cup_a_on_a_point_in_free_space() {
    let r = run_bundled("reach_static");
    assert_passes(&r);
    assert!(r.metrics.reach_distance <= 0.005);
    let phases = r
        .events
        .iter()
        .filter(|e| matches!(&e.kind, EventKind::Plan(PlanEvent::GaPhase { .. })))
        .count();
    assert!(phases >= 2, "planned in {phases} phases");
}

#[test]
fn vsga_reaches_past_an_obstacle_that_appears_on_the_way() {
    let r = run_bundled("reach_dynamic");
    assert_passes(&r);
    assert!(r.metrics.min_clearance > 0.0 && r.metrics.min_clearance.is_finite());
}

#[test]
fn the_plain_progressive_ga_avoids_the_ball_but_its_way_round_peels_the_stance_cups() {
    // Since issue #18 the plain GA aborts individuals that touch a known obstacle, as the
    // VSGA does (it used to drive into the ball). On reach_dynamic its way round the ball
    // still fails physically, for the stance cups: b and c peel (README, "Paper claims";
    // on the model alone, `compare --kinematic`, it reaches the target in 196 of 200 seeds).
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/reach_dynamic.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("planner = \"vsga\"", "planner = \"progressive_ga\"");
    let sc = Scenario::parse(&path, text).unwrap();
    let model = RobotModel::load(&sc.model_path).unwrap();
    let r = run(&model, &sc, &RunOptions::default());
    assert_eq!(r.verdict.status, Status::Fail);
    let failed: Vec<&str> = r
        .verdict
        .criteria
        .iter()
        .filter(|c| !c.passed)
        .map(|c| c.name.as_str())
        .collect();
    assert!(failed.contains(&"cup_reaches[a]"), "{failed:?}");
    assert!(!failed.contains(&"no_collision"), "{failed:?}");
    assert!(!r.metrics.cups_lost.is_empty(), "{failed:?}");
    assert!(r.metrics.min_clearance > 0.0);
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

#[test]
fn a_free_cup_that_strikes_the_floor_away_from_where_it_attaches_is_reported_and_judged() {
    // Regression (issue #15): a cup that met a surface was invisible. Here cup a, once
    // released and lifted, is lowered 4 mm into the floor where it stood, then carried
    // 60 mm and set down there, where it attaches: the first touch is a strike away from
    // the attach, the second one where it attaches.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/step_floor.toml");
    let text = std::fs::read_to_string(&path).unwrap().replacen(
        "[[task.step]]\nkind = \"swing\"",
        "[[task.step]]\nkind = \"swing\"\nlimb = \"a\"\nby = [0.0, 0.0, -0.004]\nlift = 0.02\nduration = 1.5\n[[task.step]]\nkind = \"swing\"",
        1,
    );
    let sc = Scenario::parse(&path, text).unwrap();
    let model = RobotModel::load(&sc.model_path).unwrap();
    let r = run(&model, &sc, &RunOptions::default());
    let strikes: Vec<(f64, f64)> = r
        .events
        .iter()
        .filter_map(|e| match &e.kind {
            EventKind::Sim(SimEvent::CupStruck {
                limb, speed, what, ..
            }) if limb == "a" && *what == trilimb::sim::Struck::Surface("floor".into()) => {
                Some((e.time, *speed))
            }
            _ => None,
        })
        .collect();
    assert!(strikes.len() >= 2, "{strikes:?}");
    let c = r
        .verdict
        .criteria
        .iter()
        .find(|c| c.name == "cup_strikes")
        .expect("step_floor judges cup strikes");
    assert!(!c.passed, "{c:?}");
    // The strike away from the attach is the one that fails it.
    assert!(r.metrics.cup_strikes.iter().any(|s| !s.4));
    assert!(r.metrics.cup_strikes.iter().any(|s| s.4));
}
