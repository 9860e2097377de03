//! Method B (two-grade search): the fuzzy controller of the second grade, the compliance
//! on constructed cases, the first grade's objective, and the three climb scenarios.

mod common;

use common::run_seeds;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::path::{Path, PathBuf};
use trilimb::kin;
use trilimb::kin::check::KnownObstacle;
use trilimb::model::RobotModel;
use trilimb::plan::compliance::{Compliance, RuleBase};
use trilimb::plan::{ClimbPhase, PlanEvent};
use trilimb::run::EventKind;
use trilimb::run::RunResult;
use trilimb::scenario::Scenario;
use trilimb::sim::SimEvent;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rules() -> RuleBase {
    RuleBase::load(&root().join("models/compliance.toml")).expect("bundled rule base")
}

fn model() -> RobotModel {
    RobotModel::load(&root().join("models/three_limb.toml")).expect("bundled model")
}

/// The bundled sets with only the paper's three rules.
fn paper_rules_only() -> RuleBase {
    let text = std::fs::read_to_string(root().join("models/compliance.toml")).unwrap();
    let cut = text
        .find("# Ours, completing the base")
        .expect("marker in the rule file");
    RuleBase::parse(Path::new("paper_rules.toml"), &text[..cut]).expect("parses")
}

fn set(rb: &RuleBase, name: &str) -> trilimb::plan::compliance::FuzzySet {
    rb.output.iter().find(|(n, _)| n == name).unwrap().1
}

/// The centroid of a whole triangular set (b = c): (a + b + d) / 3.
fn centre(s: trilimb::plan::compliance::FuzzySet) -> f64 {
    assert_eq!(s.b, s.c, "a triangle");
    (s.a + s.b + s.d) / 3.0
}

#[test]
fn input_membership_follows_the_trapezoids_of_the_rule_file() {
    let rb = rules();
    let input = |n: &str| rb.input.iter().find(|(k, _)| k == n).unwrap().1;
    let (ze, se) = (input("ZE"), input("SE"));
    // ZE's falling edge is SE's rising one (the bundled sets overlap in pairs).
    assert_eq!((ze.c, ze.d), (se.a, se.b));
    let m = rb.fuzzify(0.0);
    assert_eq!(m[0], 1.0);
    assert!(m[1..].iter().all(|&x| x == 0.0));
    let m = rb.fuzzify((ze.c + ze.d) / 2.0);
    assert!(
        (m[0] - 0.5).abs() < 1e-12 && (m[1] - 0.5).abs() < 1e-12,
        "{m:?}"
    );
    let m = rb.fuzzify(se.b);
    assert!(
        (m[1] - 1.0).abs() < 1e-12 && m[0] == 0.0 && m[2] == 0.0,
        "{m:?}"
    );
    let m = rb.fuzzify(5.0);
    assert_eq!(m[4], 1.0, "B is a right shoulder");
}

#[test]
fn each_paper_rule_fires_on_its_pattern_and_gives_the_papers_output() {
    let rb = paper_rules_only();
    let (ps, pm) = (centre(set(&rb, "PS")), centre(set(&rb, "PM")));
    // R1: T1 = ZE, T2 = ZE, T3 = B → Δθ3 = MS (PS), Δθ4..7 = Z.
    let r = rb.infer([0.0, 0.0, 2.0]);
    assert_eq!(r.fired, vec![("R1".to_string(), 1.0)]);
    assert!((r.dtheta[0] - ps).abs() < 1e-3, "{:?}", r.dtheta);
    assert!(
        r.dtheta[1..].iter().all(|d| d.abs() < 1e-9),
        "{:?}",
        r.dtheta
    );
    // R2: T1 = ZE, T2 = S, T3 = ZE → Δθ3 = MS, Δθ4 = Δθ5 = MB (PM), Δθ6 = Δθ7 = Z.
    let s_peak = rb.input.iter().find(|(k, _)| k == "S").unwrap().1.b;
    let r = rb.infer([0.0, s_peak, 0.0]);
    assert_eq!(r.fired, vec![("R2".to_string(), 1.0)]);
    assert!((r.dtheta[0] - ps).abs() < 1e-3);
    assert!((r.dtheta[1] - pm).abs() < 1e-3 && (r.dtheta[2] - pm).abs() < 1e-3);
    assert!(r.dtheta[3].abs() < 1e-9 && r.dtheta[4].abs() < 1e-9);
    // R3: T1 = B, T2 = ZE, T3 = ZE → Δθ3 = Z, Δθ4 = Δθ5 = MS, Δθ6 = Δθ7 = MB.
    let r = rb.infer([2.0, 0.0, 0.0]);
    assert_eq!(r.fired, vec![("R3".to_string(), 1.0)]);
    assert!(r.dtheta[0].abs() < 1e-9);
    assert!((r.dtheta[1] - ps).abs() < 1e-3 && (r.dtheta[2] - ps).abs() < 1e-3);
    assert!((r.dtheta[3] - pm).abs() < 1e-3 && (r.dtheta[4] - pm).abs() < 1e-3);
    // No torque anywhere: only the all-ZE rule, and no correction.
    let r = rb.infer([0.0, 0.0, 0.0]);
    assert_eq!(r.fired, vec![("R0 all ZE".to_string(), 1.0)]);
    assert!(r.dtheta.iter().all(|d| d.abs() < 1e-12), "{:?}", r.dtheta);
    // The full base fires R1 on R1's pattern too (with its own bar rules beside it).
    assert!(rules()
        .infer([0.0, 0.0, 2.0])
        .fired
        .iter()
        .any(|(n, a)| n == "R1" && *a == 1.0));
}

#[test]
fn centroid_defuzzification_matches_hand_computed_cases() {
    // Rectangular output sets make the centroid easy by hand: PS = [1, 2] at strength 1,
    // PM = [2, 4] at strength 0.5 → (1·1·1.5 + 0.5·2·3) / (1·1 + 0.5·2) = 2.25.
    let text = r#"
exponent = 2.0
min_distance_mm = 1.0
range = 0.2
bars = ["shank", "thigh", "coxa"]
samples = 100001
[input]
ZE = [0.0, 0.0, 0.1, 0.2]
SE = [0.1, 0.2, 0.2, 0.3]
S  = [0.2, 0.3, 0.3, 0.4]
M  = [0.3, 0.4, 0.4, 0.5]
B  = [0.4, 0.5, 9.0, 9.0]
[output]
NB = [-4.0, -4.0, -3.0, -3.0]
NM = [-3.0, -3.0, -2.0, -2.0]
NS = [-2.0, -2.0, -1.0, -1.0]
NZ = [-1.0, -1.0, -0.5, -0.5]
ZE = [-0.5, -0.5, 0.5, 0.5]
PZ = [0.5, 0.5, 1.0, 1.0]
PS = [1.0, 1.0, 2.0, 2.0]
PM = [2.0, 2.0, 4.0, 4.0]
PB = [3.0, 3.0, 4.0, 4.0]
[[rule]]
name = "a"
when = ["B", "any", "any"]
then = { theta3 = "PS" }
[[rule]]
name = "b"
when = ["M", "any", "any"]
then = { theta3 = "PM" }
[[rule]]
name = "c"
when = ["any", "B", "any"]
then = { theta4 = "PZ" }
"#;
    let rb = RuleBase::parse(Path::new("hand.toml"), text).unwrap();
    // T1 = 0.45: M at 0.5, B at 0.5. Clip both at 0.5: (0.5·1·1.5 + 0.5·2·3)/(0.5 + 1) = 2.5.
    let r = rb.infer([0.45, 0.0, 0.0]);
    assert!((r.dtheta[0] - 2.5).abs() < 1e-3, "{:?}", r.dtheta);
    // T1 = 1 (B = 1, M = 0): PS alone → its midpoint 1.5.
    let r = rb.infer([1.0, 0.0, 0.0]);
    assert!((r.dtheta[0] - 1.5).abs() < 1e-3, "{:?}", r.dtheta);
    // Nobody speaks for θ5..θ7: 0. θ4 from rule c only when T2 is B.
    assert_eq!(r.dtheta[2..], [0.0, 0.0, 0.0]);
    let r = rb.infer([1.0, 1.0, 0.0]);
    assert!((r.dtheta[1] - 0.75).abs() < 1e-3, "{:?}", r.dtheta);
}

#[test]
fn a_rule_file_naming_an_unknown_set_is_bad_input_with_the_key() {
    let text = std::fs::read_to_string(root().join("models/compliance.toml")).unwrap();
    let broken = text.replacen("theta3 = \"PS\"", "theta3 = \"PX\"", 1);
    let e = RuleBase::parse(Path::new("broken.toml"), &broken).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("broken.toml") && msg.contains("rule[0].then.theta3") && msg.contains("PX"),
        "{msg}"
    );
}

/// Stance of limb a mid-swing (thigh raised, knee bent), body at the origin.
fn limb_a_raised(m: &RobotModel) -> (Isometry3<f64>, Vec<f64>) {
    let base = Isometry3::translation(0.0, 0.0, 0.09);
    let mut q = vec![0.0; m.joints.len()];
    let a = &m.limbs[0];
    q[a.worm[1]] = 50f64.to_radians();
    q[a.worm[2]] = -70f64.to_radians();
    (base, q)
}

fn ball(at: Vector3<f64>, r: f64) -> KnownObstacle {
    KnownObstacle {
        velocity: nalgebra::Vector3::zeros(),
        name: "ball".into(),
        shape: parry3d::shape::SharedShape::ball(r as f32),
        pose: Isometry3::from_parts(Translation3::from(at), UnitQuaternion::identity()),
    }
}

/// Smallest gap between limb a's contact spheres and the obstacle (m).
fn sphere_gap(m: &RobotModel, base: &Isometry3<f64>, q: &[f64], o: &Vector3<f64>, r: f64) -> f64 {
    let poses = kin::forward(m, base, q);
    m.contact_spheres
        .iter()
        .filter(|s| m.links[s.link].name.starts_with("a_"))
        .map(|s| {
            ((poses[s.link] * nalgebra::Point3::from(s.center)).coords - o).norm() - s.radius - r
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn compliance_raises_clearance_when_an_obstacle_nears_each_bar_in_turn() {
    let m = model();
    let comp = Compliance::new(&m, rules(), 0);
    let (base, q0) = limb_a_raised(&m);
    let poses = kin::forward(&m, &base, &q0);
    let link = |n: &str| poses[m.link_id(n).unwrap()];
    let a = &m.limbs[0];
    // Bar 1 (shank): a ball 15 mm past the middle of the shank, above it.
    // Bar 2 (thigh): above the middle of the thigh. Bar 3 (coxa): beside the coxa.
    let cases = [
        (
            0usize,
            link("a_shank") * nalgebra::Point3::new(0.055, 0.0, 0.045),
        ),
        (1, link("a_thigh") * nalgebra::Point3::new(0.05, 0.0, 0.045)),
        (2, link("a_coxa") * nalgebra::Point3::new(0.02, 0.05, 0.0)),
    ];
    for (bar, p) in cases {
        let o = p.coords;
        let r = 0.02;
        let obstacles = [ball(o, r)];
        let mut q = q0.clone();
        let before = sphere_gap(&m, &base, &q, &o, r);
        let first = comp.tick(&m, &kin::forward(&m, &base, &q), &obstacles);
        let biggest = (0..3)
            .max_by(|x, y| first.torque[*x].total_cmp(&first.torque[*y]))
            .unwrap();
        assert_eq!(
            biggest,
            bar,
            "bar {} should feel the largest torque: {:?}",
            bar + 1,
            first.torque
        );
        assert!(
            !first.fired.is_empty(),
            "bar {}: no rule fired at T = {:?}",
            bar + 1,
            first.torque
        );
        for _ in 0..50 {
            let t = comp.tick(&m, &kin::forward(&m, &base, &q), &obstacles);
            for k in 0..3 {
                q[a.worm[k]] += t.dq[k];
            }
        }
        let after = sphere_gap(&m, &base, &q, &o, r);
        assert!(
            after > before + 0.001,
            "bar {}: gap {:.1} mm -> {:.1} mm",
            bar + 1,
            before * 1e3,
            after * 1e3
        );
    }
}

#[test]
fn compliance_does_nothing_without_an_obstacle_nearby() {
    let m = model();
    let comp = Compliance::new(&m, rules(), 0);
    let (base, q) = limb_a_raised(&m);
    let far = [ball(Vector3::new(1.0, 1.0, 1.0), 0.02)];
    let t = comp.tick(&m, &kin::forward(&m, &base, &q), &far);
    assert_eq!(t.torque, [0.0; 3]);
    assert_eq!(t.dq, [0.0; 3]);
}

fn load(name: &str) -> (RobotModel, Scenario) {
    let sc = Scenario::load(&root().join("worlds").join(format!("{name}.toml"))).unwrap();
    let m = RobotModel::load(&sc.model_path).unwrap();
    (m, sc)
}

fn failures(rs: &[RunResult]) -> Vec<(u64, Vec<String>)> {
    rs.iter()
        .filter(|r| !r.verdict.passed())
        .map(|r| {
            (
                r.seed,
                r.verdict
                    .criteria
                    .iter()
                    .filter(|c| !c.passed)
                    .map(|c| format!("{}: {}", c.name, c.measured))
                    .collect(),
            )
        })
        .collect()
}

/// The swing phases of a run (the paper's Fig. 15), in order.
fn phases(r: &RunResult) -> Vec<ClimbPhase> {
    r.events
        .iter()
        .filter_map(|e| match &e.kind {
            EventKind::Plan(PlanEvent::SwingPhase { phase, .. }) => Some(*phase),
            _ => None,
        })
        .collect()
}

/// The seed set of the climb tests (README, "Method B").
const SEEDS: [u64; 10] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9];

#[test]
fn climb_wall_puts_cup_a_on_the_wall_for_every_seed_of_the_set() {
    let (m, sc) = load("climb_wall");
    let rs = run_seeds(&m, &sc, &SEEDS);
    assert!(failures(&rs).is_empty(), "{:?}", failures(&rs));
}

#[test]
fn climb_wall_sudden_obstacle_passes_in_three_phases_for_every_seed_of_the_set() {
    let (m, sc) = load("climb_wall_sudden_obstacle");
    let rs = run_seeds(&m, &sc, &SEEDS);
    assert!(failures(&rs).is_empty(), "{:?}", failures(&rs));
    for r in &rs {
        let p = phases(r);
        let i1 = p.iter().position(|&x| x == ClimbPhase::One);
        let i2 = p.iter().position(|&x| x == ClimbPhase::Two);
        let i3 = p.iter().position(|&x| x == ClimbPhase::Three);
        assert!(
            matches!((i1, i2, i3), (Some(a), Some(b), Some(c)) if a < b && b < c),
            "seed {}: {p:?}",
            r.seed
        );
    }
}

#[test]
fn without_compliance_the_sudden_obstacle_run_fails_on_clearance() {
    let (m, mut sc) = load("climb_wall_sudden_obstacle");
    sc.task.compliance.as_mut().unwrap().enabled = false;
    let rs = run_seeds(&m, &sc, &SEEDS);
    for r in &rs {
        let c = r
            .verdict
            .criteria
            .iter()
            .find(|c| c.name == "min_clearance")
            .unwrap();
        assert!(
            !c.passed,
            "seed {}: without compliance the clearance held ({})",
            r.seed, c.measured
        );
    }
}

#[test]
fn a_climb_is_deterministic_per_seed() {
    let (m, sc) = load("climb_wall_sudden_obstacle");
    let rs = run_seeds(&m, &sc, &[3, 3]);
    assert_eq!(rs[0].trajectory, rs[1].trajectory);
    assert_eq!(phases(&rs[0]), phases(&rs[1]));
}

#[test]
fn climb_wall_two_cups_puts_cups_a_and_b_on_the_wall_for_every_seed_of_the_set() {
    let (m, sc) = load("climb_wall_two_cups");
    let rs = run_seeds(&m, &sc, &SEEDS);
    assert!(failures(&rs).is_empty(), "{:?}", failures(&rs));
    for r in &rs {
        // Limb b moved while the robot hung on one wall cup (a) and one floor cup (c).
        let at = |want: &dyn Fn(&EventKind) -> bool| r.events.iter().position(|e| want(&e.kind));
        let a_on_wall = at(
            &|k| matches!(k, EventKind::Sim(SimEvent::CupAttached { limb, surface, .. }) if limb == "a" && surface == "wall"),
        );
        let b_released =
            at(&|k| matches!(k, EventKind::Sim(SimEvent::CupReleased { limb }) if limb == "b"));
        let b_on_wall = at(
            &|k| matches!(k, EventKind::Sim(SimEvent::CupAttached { limb, surface, .. }) if limb == "b" && surface == "wall"),
        );
        assert!(
            matches!((a_on_wall, b_released, b_on_wall), (Some(x), Some(y), Some(z)) if x < y && y < z),
            "seed {}: a on the wall {a_on_wall:?}, b released {b_released:?}, b on the wall {b_on_wall:?}",
            r.seed
        );
    }
}

#[test]
fn a_bar_sweeping_across_the_knees_path_is_avoided_as_it_moves() {
    // Regression (issue #15): perception froze a moving obstacle at its first pose, so the
    // second grade never saw it come; with the old build seed 2 of 0-4 lost its cups.
    // Now it is reported every tick (one latency late), and the checker counts it 1 s
    // ahead along its velocity.
    let (m, sc) = load("climb_wall_moving_obstacle");
    let rs = run_seeds(&m, &sc, &[0, 1, 2, 3, 4]);
    assert!(failures(&rs).is_empty(), "{:?}", failures(&rs));
    for r in &rs {
        // The bar was answered while it moved: the second grade switched on.
        assert!(
            phases(r).contains(&ClimbPhase::Two),
            "seed {}: {:?}",
            r.seed,
            phases(r)
        );
        assert!(r.metrics.min_clearance >= 0.007, "seed {}", r.seed);
    }
}
