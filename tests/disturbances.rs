//! Pushes and dynamic obstacles against the three-cup stance (issue #15): a light one the
//! cups hold, a heavy one that tears a cup off, each with the estimate that puts the
//! threshold between them. The cup limits are the sidecar's: 120 N pull-off, 60 N shear,
//! 3 N·m peel, read over a 5 ms window.

use std::path::Path;
use trilimb::model::RobotModel;
use trilimb::run::{run, EventKind, RunOptions, RunResult};
use trilimb::scenario::Scenario;
use trilimb::sim::SimEvent;

/// `stand` (three cups, hold still) with `extra` appended and its criteria replaced by
/// `criteria`.
fn stand_with(extra: &str, criteria: &str) -> RunResult {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let cut = text.find("[criteria]").unwrap();
    let text = format!(
        "{}{extra}\n[criteria]\n{criteria}\n",
        &text[..cut]
            .replace("duration = 10.5", "duration = 3.0")
            .replace("duration = 10.0", "duration = 2.5")
    );
    let sc = Scenario::parse(&path, text).expect("scenario");
    let model = RobotModel::load(&sc.model_path).unwrap();
    sc.check_model(&model).expect("links of the model");
    run(&model, &sc, &RunOptions::default())
}

fn lost(r: &RunResult) -> Vec<String> {
    r.metrics.cups_lost.iter().map(|l| l.0.clone()).collect()
}

#[test]
fn a_light_push_on_the_body_is_held_and_a_heavy_one_tears_a_cup_off() {
    // A horizontal push F on the body, 0.5 s long. Shear: about F/3 per cup (the three
    // share it; the solver's split is uneven, so the heavy case is far past the limit). The
    // tipping moment F·h (h ≈ 0.1 m, the body over the floor) is held by normal forces
    // across the ~0.2 m between cups: about F/2 of pull on the windward cups.
    // Light, 20 N: ~7 N shear, ~10 N pull per cup, far inside 60 N / 120 N.
    let push = |f: f64| {
        format!(
            "[[disturbance]]\nlink = \"base_link\"\nstart = 1.0\nduration = 0.5\nforce = [{f}, 0.0, 0.0]\n"
        )
    };
    let light = stand_with(&push(20.0), "no_cup_lost = true\ntask_complete = true");
    assert!(light.verdict.passed(), "{:?}", light.verdict.criteria);
    let on: Vec<bool> = light
        .events
        .iter()
        .filter_map(|e| match &e.kind {
            EventKind::Disturbance { on, .. } => Some(*on),
            _ => None,
        })
        .collect();
    assert_eq!(on, vec![true, false], "the push starts and ends");
    // The push was felt: the cups' shear rose well above standing (2.3 N at rest).
    let peak_shear = light
        .metrics
        .peak_cup_loads
        .iter()
        .map(|l| l.2)
        .fold(0.0, f64::max);
    assert!(peak_shear > 4.0, "peak shear {peak_shear:.2} N");
    // Heavy, 400 N: ~130 N of shear per cup, over twice the 60 N limit.
    let heavy = stand_with(&push(400.0), "expect_cup_lost = true");
    assert!(heavy.verdict.passed(), "{:?}", heavy.verdict.criteria);
    assert!(!lost(&heavy).is_empty());
    // No cup let go before the push started.
    assert!(heavy.metrics.cups_lost.iter().all(|l| l.3 >= 1.0));
}

#[test]
fn a_light_ball_dropped_on_the_body_is_held_and_a_heavy_ball_thrown_at_it_tears_a_cup_off() {
    // Light: a 50 g ball dropped 0.15 m onto the body: v = √(2·g·0.15) ≈ 1.7 m/s, momentum
    // ≈ 0.09 N·s; even stopped within 1 ms that is ~90 N for one step, ~18 N over the 5 ms
    // load window, shared by three cups, and it presses them on (no pull).
    let drop = "[[obstacle]]\nname = \"pebble\"\nshape = \"sphere\"\nradius = 0.015\nmass = 0.05\nspawn = 1.0\nxyz = [0.0, 0.0, 0.3]\n";
    let light = stand_with(drop, "no_cup_lost = true\ntask_complete = true");
    assert!(light.verdict.passed(), "{:?}", light.verdict.criteria);
    // It was really dropped and met the body or a leg: a dynamic body falls and stops.
    assert!(light
        .events
        .iter()
        .any(|e| matches!(&e.kind, EventKind::Sim(SimEvent::ObstacleSpawned { name }) if name == "pebble")));
    // Heavy: a 3 kg ball thrown at the body at 3 m/s: momentum 9 N·s; stopped within
    // ~20 ms that is ~450 N on the body, ~150 N of shear per cup, over twice the limit.
    let throw = "[[obstacle]]\nname = \"boulder\"\nshape = \"sphere\"\nradius = 0.04\nmass = 3.0\nvelocity = [-3.0, 0.0, 0.0]\nspawn = 1.0\nxyz = [0.2, 0.0, 0.1]\n";
    let heavy = stand_with(throw, "expect_cup_lost = true");
    assert!(heavy.verdict.passed(), "{:?}", heavy.verdict.criteria);
    assert!(heavy.metrics.cups_lost.iter().all(|l| l.3 >= 1.0));
}
