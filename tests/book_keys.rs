//! The scenario reference (`docs/reference/scenario.md`) and the planner parameter page
//! against the parser: every documented key is accepted at its example, with the default
//! and the bounds the page states.

mod common;
mod reference;

use reference::{all_documented, parse, simple_bounds, toml_number, value, Documented};
use trilimb::scenario::Scenario;

/// Every documented key is one the parser accepts: set to its example in the bundled file
/// the section names, the file parses; the same key misspelled is refused, naming it (so
/// the base would have refused an unknown key: the probe can fail).
#[test]
fn every_documented_key_is_accepted_by_the_parser() {
    let all = all_documented();
    assert!(all.len() > 150, "{} documented keys", all.len());
    let mut wrong = vec![];
    for d in &all {
        let pair = format!("{} = {}", d.row.key, d.row.example);
        let (base, doc) = d.set(std::slice::from_ref(&pair));
        if let Err(e) = parse(&base, &doc) {
            wrong.push(format!(
                "{}: {pair} refused in {}: {e}",
                d.name(),
                d.place.base
            ));
            continue;
        }
        let typo = format!("{}_x", d.row.key);
        let (base, doc) = d.set(&[format!("{typo} = {}", d.row.example)]);
        match parse(&base, &doc) {
            Ok(_) => wrong.push(format!("{}: a misspelled key is accepted too", d.name())),
            Err(e) if !e.contains(&typo) => wrong.push(format!(
                "{}: the misspelling's error does not name it: {e}",
                d.name()
            )),
            Err(_) => {}
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
}

/// The value the parsed scenario holds for a key path that has a default (element `i` of an
/// array), as TOML.
fn actual(sc: &Scenario, path: &str, i: usize) -> Option<toml::Value> {
    use toml::Value as V;
    let f = |x: f64| Some(V::Float(x));
    let arr = |x: &[f64]| Some(V::Array(x.iter().map(|v| V::Float(*v)).collect()));
    let wall = sc.world.wall.as_ref();
    match path {
        "description" => Some(V::String(sc.description.clone())),
        "seed" => Some(V::Integer(sc.seed as i64)),
        "obstacle" => Some(V::Array(vec![])).filter(|_| sc.obstacles.is_empty()),
        "disturbance" => Some(V::Array(vec![])).filter(|_| sc.disturbances.is_empty()),
        "world.gravity" => arr(&sc.world.gravity),
        "world.floor_friction" => f(sc.world.floor_friction),
        "world.wall.x" => f(wall?.x),
        "world.wall.height" => f(wall?.height),
        "world.wall.width" => f(wall?.width),
        "world.wall.friction" => f(wall?.friction),
        "robot.base_xy" => arr(&sc.robot.base_xy),
        "robot.base_yaw_deg" => f(sc.robot.base_yaw_deg),
        "robot.stance_hip_pitch_deg" => f(sc.robot.stance_hip_pitch_deg),
        "robot.stance_knee_deg" => f(sc.robot.stance_knee_deg),
        "robot.stance_hip_yaw_deg" => arr(&sc.robot.stance_hip_yaw_deg),
        "robot.attached" => Some(V::Array(sc.attached().into_iter().map(V::String).collect())),
        "sim.dt" => f(sc.sim.dt),
        "sim.control_rate" => f(sc.sim.control_rate),
        "sim.solver_iterations" => Some(V::Integer(sc.sim.solver_iterations as i64)),
        "sim.articulation" => Some(V::String(sc.sim.articulation.name().into())),
        "perception.latency" => f(sc.perception.latency),
        "planning.clock" => Some(V::String(sc.planning.clock.name().into())),
        "planning.cpu_factor" => f(sc.planning.cpu_factor),
        "perception.prediction_horizon" => f(sc.perception.prediction_horizon),
        "perception.prediction_samples" => {
            Some(V::Integer(sc.perception.prediction_samples as i64))
        }
        "perception.replan_distance" => f(sc.perception.replan_distance),
        "task.planner" => Some(V::String(sc.task.planner.clone())),
        "task.plan_budget" => f(sc.task.plan_budget),
        "task.drift_limit" => f(sc.task.drift_limit),
        "task.attach_tolerance" => f(sc.task.attach_tolerance),
        "task.step" => Some(V::Array(vec![])).filter(|_| sc.task.step.is_empty()),
        "task.step[].center" | "task.step[].margin" | "task.step[].lift" => {
            use trilimb::scenario::Step;
            match (&sc.task.step[i], path) {
                (Step::ShiftBody { center, .. }, "task.step[].center") => Some(V::Boolean(*center)),
                (Step::ShiftBody { margin, .. }, "task.step[].margin") => f(*margin),
                (Step::Swing { lift, .. }, "task.step[].lift") => f(*lift),
                _ => None,
            }
        }
        "task.reach.balance_margin" => f(sc.task.reach.as_ref()?.balance_margin),
        "task.compliance.enabled" => Some(V::Boolean(sc.task.compliance.as_ref()?.enabled)),
        "obstacle[].spawn_jitter" => f(sc.obstacles[i].spawn_jitter),
        "obstacle[].rpy_deg" => arr(&sc.obstacles[i].rpy_deg),
        "obstacle[].friction" => f(sc.obstacles[i].friction),
        "obstacle[].path" => Some(V::Array(vec![])).filter(|_| sc.obstacles[i].path.is_empty()),
        "disturbance[].force" => arr(&sc.disturbances[i].force),
        "disturbance[].torque" => arr(&sc.disturbances[i].torque),
        "criteria.cup_strikes.near" => f(sc.criteria.cup_strikes?.near),
        "criteria.cup_strikes.lift_off" => f(sc.criteria.cup_strikes?.lift_off),
        _ => None,
    }
}

/// Two TOML values equal as a scenario means them (an integer and a float of one value).
fn same(a: &toml::Value, b: &toml::Value) -> bool {
    use toml::Value as V;
    match (a, b) {
        (V::Integer(x), V::Float(y)) | (V::Float(y), V::Integer(x)) => (*x as f64) == *y,
        (V::Array(x), V::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(a, b)| same(a, b))
        }
        _ => a == b,
    }
}

/// Every default the Reference states is the one the parser uses: the section's bundled
/// file with the key taken out (from an element that has it, or the first) parses to that
/// value.
#[test]
fn every_documented_default_is_the_code_s_default() {
    let mut checked = 0;
    let mut wrong = vec![];
    for d in all_documented().iter().filter(|d| d.row.default.is_some()) {
        let want = value(d.row.default.as_deref().unwrap());
        let (base, doc, index) = d.without();
        let path = d.name();
        match parse(&base, &doc) {
            Err(e) => wrong.push(format!(
                "{path}: without it {} does not parse: {e}",
                d.place.base
            )),
            Ok(sc) => match actual(&sc, &path, index) {
                None => wrong.push(format!("{path}: its default is not checked by this test")),
                Some(got) if !same(&got, &want) => {
                    wrong.push(format!("{path}: documented {want}, the code uses {got}"))
                }
                Some(_) => checked += 1,
            },
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
    assert!(checked >= 40, "{checked} defaults checked");
}

/// Every bound stated as `A to B` is the one the code checks: each end is accepted in the
/// section's bundled file, and a value just past it is refused, naming the key.
#[test]
fn every_simple_documented_bound_is_the_code_s_bound() {
    let all: Vec<(Documented, (f64, f64))> = all_documented()
        .into_iter()
        .filter_map(|d| simple_bounds(&d.row.bounds).map(|b| (d, b)))
        .collect();
    assert!(all.len() >= 100, "{} keys with simple bounds", all.len());
    let mut wrong = vec![];
    for (d, (lo, hi)) in &all {
        let integer = d.row.ty == "integer";
        // A value at a bound is tried alone, then with the keys that bound this one at the
        // same value (a minimum at its maximum's bound); a value past it alone, so that the
        // error is about this key.
        let with_value = |v: f64, partners: bool| {
            let mut set = vec![format!("{} = {}", d.row.key, toml_number(v, &d.row.ty))];
            if partners {
                for p in &d.row.partners {
                    set.push(format!("{p} = {}", toml_number(v, &d.row.ty)));
                }
            }
            let (base, doc) = d.set(&set);
            parse(&base, &doc)
        };
        let step = |b: f64| {
            if integer {
                1.0
            } else {
                (b.abs() * 1e-6).max(1e-12)
            }
        };
        for (at, past) in [(*lo, lo - step(*lo)), (*hi, hi + step(*hi))] {
            if let Err(e) = with_value(at, false).or_else(|_| with_value(at, true)) {
                wrong.push(format!(
                    "{} = {at} (a documented bound) is refused: {e}",
                    d.name()
                ));
            }
            match with_value(past, false) {
                Ok(_) => wrong.push(format!(
                    "{} = {past} (past a documented bound) is accepted",
                    d.name()
                )),
                Err(e) if !e.contains(d.row.key.as_str()) => wrong.push(format!(
                    "{} = {past} is refused without naming the key: {e}",
                    d.name()
                )),
                Err(_) => {}
            }
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
}
