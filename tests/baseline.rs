//! The RRT-Connect baseline on the Method A scenarios: it passes them, and re-plans when
//! the ball of reach_dynamic is perceived.

mod common;

use std::path::PathBuf;
use trilimb::model::RobotModel;
use trilimb::plan::PlanEvent;
use trilimb::run::EventKind;
use trilimb::scenario::Scenario;

fn load(name: &str) -> (RobotModel, Scenario) {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("worlds/{name}.toml"));
    let mut sc = Scenario::load(&p).unwrap();
    sc.task.planner = "rrt_connect".into();
    let m = RobotModel::load(&sc.model_path).unwrap();
    (m, sc)
}

fn runs(name: &str, seeds: &[u64]) -> Vec<trilimb::run::RunResult> {
    let (m, sc) = load(name);
    common::run_seeds(&m, &sc, seeds)
}

fn path_phases(r: &trilimb::run::RunResult) -> usize {
    r.events
        .iter()
        .filter(|e| matches!(&e.kind, EventKind::Plan(PlanEvent::PathFound { .. })))
        .count()
}

#[test]
fn rrt_connect_reaches_the_static_target_for_five_seeds() {
    for r in runs("reach_static", &[0, 1, 2, 3, 4]) {
        let failed: Vec<String> = r
            .verdict
            .criteria
            .iter()
            .filter(|c| !c.passed)
            .map(|c| format!("{}: {}", c.name, c.measured))
            .collect();
        assert!(r.verdict.passed(), "seed {}: {failed:?}", r.seed);
        assert_eq!(path_phases(&r), 1);
    }
}

#[test]
fn rrt_connect_replans_around_the_ball_of_reach_dynamic() {
    // Measured (README, "Baseline"): seeds 0, 1, 2 pass; in 3 and 4 the re-planned path's
    // corners jolt the limb past the ball and the two stance cups let go (peel, then shear).
    let rs = runs("reach_dynamic", &[0, 1, 2, 3, 4]);
    let passed: Vec<u64> = rs
        .iter()
        .filter(|r| r.verdict.passed())
        .map(|r| r.seed)
        .collect();
    assert!(passed.len() >= 3, "passed seeds {passed:?}");
    for r in rs.iter().filter(|r| r.verdict.passed()) {
        assert_eq!(
            path_phases(r),
            2,
            "seed {}: one path before the ball, one after",
            r.seed
        );
        assert!(r.metrics.min_clearance > 0.0, "seed {}", r.seed);
    }
}
