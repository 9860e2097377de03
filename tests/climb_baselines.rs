//! The baselines on the climb (README, "Baselines on the climb"): RRT-Connect and the
//! GAs share the first grade's objective and spline, and re-plan the swing when the ball of
//! climb_wall_sudden_obstacle threatens it, instead of Method B's virtual compliance.

mod common;

use std::path::PathBuf;
use trilimb::model::RobotModel;
use trilimb::plan::{PlanEvent, PlannerKind};
use trilimb::run::EventKind;
use trilimb::run::RunResult;
use trilimb::scenario::Scenario;

fn load(name: &str, planner: &str) -> (RobotModel, Scenario) {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("worlds/{name}.toml"));
    let mut sc = Scenario::load(&p).unwrap();
    sc.task.planner = planner.into();
    let m = RobotModel::load(&sc.model_path).unwrap();
    (m, sc)
}

fn runs(name: &str, planner: &str, seeds: &[u64]) -> Vec<RunResult> {
    let (m, sc) = load(name, planner);
    common::run_seeds(&m, &sc, seeds)
}

/// The re-plans of a run by `planner`, with their times.
fn replans(r: &RunResult, planner: &str) -> Vec<f64> {
    let kind = PlannerKind::from_name(planner).expect("a planner");
    r.events
        .iter()
        .filter(|e| {
            matches!(&e.kind, EventKind::Plan(PlanEvent::Replanned { planner, .. }) if *planner == kind)
        })
        .map(|e| e.time)
        .collect()
}

fn failed(r: &RunResult) -> Vec<String> {
    r.verdict
        .criteria
        .iter()
        .filter(|c| !c.passed)
        .map(|c| format!("{}: {}", c.name, c.measured))
        .collect()
}

#[test]
fn without_an_obstacle_rrt_connect_climbs_like_the_two_grade_planner() {
    // No obstacle: nothing to re-plan; the run follows the first grade's spline.
    for r in runs("climb_wall", "rrt_connect", &[0, 1]) {
        assert!(r.verdict.passed(), "seed {}: {:?}", r.seed, failed(&r));
        assert!(replans(&r, "rrt_connect").is_empty());
    }
}

#[test]
fn rrt_connect_replans_around_the_sudden_obstacle_once_per_run() {
    let rs = runs("climb_wall_sudden_obstacle", "rrt_connect", &[0, 1, 2, 3]);
    for r in &rs {
        let rp = replans(r, "rrt_connect");
        assert_eq!(rp.len(), 1, "seed {}: {rp:?}", r.seed);
        // Planned after perception: the obstacle was reported before the re-plan.
        let perceived = r
            .events
            .iter()
            .find(|e| matches!(e.kind, EventKind::ObstaclePerceived { .. }))
            .map(|e| e.time)
            .expect("perceived");
        let replanned = rp[0];
        assert!(replanned >= perceived, "{replanned} < {perceived}");
    }
    // Measured (README, "Baselines on the climb"): seeds 0-9 all pass, 10.9-17.5 mm from
    // the ball.
    for r in &rs {
        assert!(r.verdict.passed(), "seed {}: {:?}", r.seed, failed(r));
    }
}

#[test]
fn the_variable_structure_ga_replans_past_the_ball() {
    for r in runs("climb_wall_sudden_obstacle", "vsga", &[1]) {
        assert_eq!(replans(&r, "vsga").len(), 1, "seed {}", r.seed);
        assert!(r.verdict.passed(), "seed {}: {:?}", r.seed, failed(&r));
    }
}
