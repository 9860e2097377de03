//! The planning clock: under the modelled clock a search takes simulated time, so a slower
//! computer decides later about the same sudden obstacle, and the run stays deterministic.

use std::path::Path;
use trilimb::model::RobotModel;
use trilimb::plan::CallKind;
use trilimb::run::{run, EventKind, RunOptions, RunResult};
use trilimb::scenario::{PlanningClock, Scenario};

/// `reach_dynamic` (the VSGA; a ball appears between the cup and the target at 4 s) on a
/// computer `cpu_factor` times slower than the calibration machine.
fn reach_dynamic(clock: PlanningClock, cpu_factor: f64) -> RunResult {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/reach_dynamic.toml");
    let mut sc = Scenario::load(&path).unwrap();
    let model = RobotModel::load(&sc.model_path).unwrap();
    sc.planning.clock = clock;
    sc.planning.cpu_factor = cpu_factor;
    run(&model, &sc, &RunOptions::default())
}

/// s from the ball's perception until the first search started after it has decided (its
/// start plus the latency the clock charged).
fn reaction(r: &RunResult) -> f64 {
    let seen = r
        .events
        .iter()
        .find(|e| matches!(e.kind, EventKind::ObstaclePerceived { .. }))
        .expect("the ball is perceived")
        .time;
    let call = r
        .planning_calls
        .iter()
        .find(|c| c.kind == CallKind::Next && c.start >= seen - 1e-9)
        .expect("a GA phase is planned after the ball is perceived");
    call.start + call.latency - seen
}

#[test]
fn a_slower_computer_decides_later_about_the_same_sudden_obstacle() {
    let fast = reach_dynamic(PlanningClock::Modelled, 1.0);
    let slow = reach_dynamic(PlanningClock::Modelled, 30.0);
    let free = reach_dynamic(PlanningClock::Free, 1.0);
    // Without a clock the decision is there the moment the ball is seen.
    assert!(reaction(&free) < 1e-9, "free clock: {}", reaction(&free));
    // The same search, 30 times slower: its decision comes 30 times later.
    let (f, s) = (reaction(&fast), reaction(&slow));
    assert!(
        f > 0.0 && s > 10.0 * f,
        "reaction {f:.4} s at 1x, {s:.4} s at 30x"
    );
    // While a phase is being planned the limb holds, so the cup gets there later.
    let goal = |r: &RunResult| r.metrics.reach_time.expect("the cup reaches the target");
    assert!(
        goal(&slow) > goal(&fast) + 1.0,
        "reached at {:.2} s at 1x, {:.2} s at 30x",
        goal(&fast),
        goal(&slow)
    );
    assert!(fast.verdict.passed() && slow.verdict.passed());
    // 200 times slower, the phases no longer fit in the run: the task fails (at 100x the
    // cup gets there at 23.0 s of the run's 24 s).
    let slower = reach_dynamic(PlanningClock::Modelled, 200.0);
    assert!(!slower.verdict.passed());
    assert!(!slower.metrics.task_complete);
}

#[test]
fn the_modelled_clock_gives_the_same_run_for_the_same_seed() {
    let a = reach_dynamic(PlanningClock::Modelled, 10.0);
    let b = reach_dynamic(PlanningClock::Modelled, 10.0);
    assert_eq!(a.trajectory, b.trajectory);
    let charged = |r: &RunResult| -> Vec<(f64, f64)> {
        r.planning_calls
            .iter()
            .map(|c| (c.start, c.latency))
            .collect()
    };
    assert_eq!(charged(&a), charged(&b));
    assert!(!a.planning_calls.is_empty());
}
