//! The second grade as the paper states it (issue #18, item 5). Fast, kinematic cases: the
//! paper's R3 fires where the shank is closest, the all-ZE rule gives no correction, eq. 14
//! as a vector resultant cancels opposite forces, and the weighted defuzzification grows
//! with the input. Physical runs of climb_wall_sudden_obstacle (seeds 0..=9) with the three
//! variants the issue names: the paper's R1–R3 (with the all-ZE rule) alone, the whole
//! base, and the whole base without the clock slow-down; each run reports its verdict,
//! its smallest clearance, how often each rule fired and the bar torques the bars saw.
//! `cargo test --release --test compliance_rules -- --nocapture` prints the tables the
//! README quotes; `... -- --ignored --nocapture` runs the variants on the randomised sweep
//! (`TRILIMB_RUNS` seeds from 0, default 50).

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use trilimb::kin;
use trilimb::kin::check::KnownObstacle;
use trilimb::model::RobotModel;
use trilimb::plan::compliance::{Compliance, Defuzzify, Resultant, RuleBase};
use trilimb::plan::Telemetry;
use trilimb::run::{run_observed, RunObserver, RunOptions, Snapshot};
use trilimb::scenario::Scenario;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn model() -> RobotModel {
    RobotModel::load(&root().join("models/three_limb.toml")).expect("bundled model")
}

const SEEDS: [u64; 10] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9];
/// Where the bundled rule file's own bar rules (R4 on) begin.
const OURS: &str = "# Ours, completing the base";

fn rule_text() -> String {
    std::fs::read_to_string(root().join("models/compliance.toml")).unwrap()
}

/// The bundled file cut before our bar rules: its sets, R1–R3 and the all-ZE rule.
fn paper_text(text: &str) -> String {
    text[..text.find(OURS).expect("marker in the rule file")].to_string()
}

/// `text` with a top-level key set (it must be in the file already).
fn with_key(text: &str, key: &str, value: &str) -> String {
    let at = text
        .lines()
        .find(|l| l.starts_with(&format!("{key} =")))
        .unwrap_or_else(|| panic!("{key} in the rule file"));
    text.replacen(at, &format!("{key} = {value}"), 1)
}

fn parse(text: &str) -> RuleBase {
    RuleBase::parse(Path::new("variant.toml"), text).expect("the variant parses")
}

/// Limb a mid-swing (thigh raised 50°, knee bent 70°), body 90 mm up at the origin.
fn limb_a_raised(m: &RobotModel) -> Vec<Isometry3<f64>> {
    let mut q = vec![0.0; m.joints.len()];
    let a = &m.limbs[0];
    q[a.worm[1]] = 50f64.to_radians();
    q[a.worm[2]] = -70f64.to_radians();
    kin::forward(m, &Isometry3::translation(0.0, 0.0, 0.09), &q)
}

fn ball(at: Vector3<f64>, r: f32) -> KnownObstacle {
    KnownObstacle {
        velocity: Vector3::zeros(),
        name: "ball".into(),
        shape: parry3d::shape::SharedShape::ball(r),
        pose: Isometry3::from_parts(Translation3::from(at), UnitQuaternion::identity()),
    }
}

/// World centres of `link`'s contact spheres, in order along the bar.
fn sphere_centres(m: &RobotModel, poses: &[Isometry3<f64>], link: &str) -> Vec<Vector3<f64>> {
    let id = m.link_id(link).unwrap();
    m.contact_spheres
        .iter()
        .filter(|s| s.link == id)
        .map(|s| (poses[id] * Point3::from(s.center)).coords)
        .collect()
}

#[test]
fn with_the_calibrated_sets_r3_fires_where_the_shank_is_closest() {
    let m = model();
    let rules = parse(&rule_text());
    let comp = Compliance::new(&m, rules.clone(), 0);
    let poses = limb_a_raised(&m);
    let shank = sphere_centres(&m, &poses, "a_shank");
    let thigh = sphere_centres(&m, &poses, "a_thigh");
    // A 30 mm ball (the scenario's) 8 mm off the shank's last sphere (the stop distance),
    // on the side away from the thigh.
    let tip = shank[shank.len() - 1];
    let away = (tip - thigh[thigh.len() / 2]).normalize();
    let o = ball(tip + away * (0.014 + 0.008 + 0.030), 0.030);
    let (_, torque, _) = comp.loads(&m, &poses, std::slice::from_ref(&o));
    assert!(torque[0] > torque[1] && torque[0] > torque[2], "{torque:?}");
    let inf = rules.infer(torque);
    let r3 = inf.fired.iter().find(|(n, _)| n == "R3").map(|(_, a)| *a);
    assert!(r3.is_some_and(|a| a > 0.0), "{torque:?}: {:?}", inf.fired);
    // R3 bends the knee (θ6, θ7) and not the yaw (θ3); the tick turns the knee.
    let tick = comp.tick(&m, &poses, &[o]);
    assert!(tick.dtheta[3] > 0.0 && tick.dq[2] != 0.0, "{tick:?}");
}

#[test]
fn the_all_ze_rule_gives_no_correction() {
    let rules = parse(&rule_text());
    let inf = rules.infer([0.0, 0.0, 0.0]);
    assert_eq!(inf.fired, vec![("R0 all ZE".to_string(), 1.0)]);
    // ZE's centroid on the sampled universe: 0 up to rounding.
    assert!(inf.dtheta.iter().all(|d| d.abs() < 1e-12), "{inf:?}");
    // A ball far from the limb (torques in ZE): the limb is not moved.
    let m = model();
    let comp = Compliance::new(&m, rules, 0);
    let poses = limb_a_raised(&m);
    let tick = comp.tick(&m, &poses, &[ball(Vector3::new(0.0, 0.4, 0.5), 0.03)]);
    assert!(tick.dq.iter().all(|d| d.abs() < 1e-12), "{tick:?}");
}

#[test]
fn the_vector_resultant_of_opposite_equal_forces_is_zero_and_their_sum_is_not() {
    let f = [Vector3::new(0.0, 0.0, 0.3), Vector3::new(0.0, 0.0, -0.3)];
    assert_eq!(Resultant::Vector.compose(&f), 0.0);
    assert!((Resultant::Sum.compose(&f) - 0.6).abs() < 1e-12);
    // Forces along one line add the same either way.
    let g = [Vector3::new(0.1, 0.0, 0.0), Vector3::new(0.2, 0.0, 0.0)];
    assert!((Resultant::Vector.compose(&g) - Resultant::Sum.compose(&g)).abs() < 1e-12);
    // On the limb: a small ball centred on the thigh's axis between its 3rd and 4th
    // spheres pushes the two halves of the bar apart; composed, they nearly cancel.
    let m = model();
    let poses = limb_a_raised(&m);
    let thigh = sphere_centres(&m, &poses, "a_thigh");
    let mid = (thigh[2] + thigh[3]) / 2.0;
    let o = [ball(mid, 0.002)];
    let text = rule_text();
    let sum = Compliance::new(&m, parse(&with_key(&text, "resultant", "\"sum\"")), 0);
    let vector = Compliance::new(&m, parse(&with_key(&text, "resultant", "\"vector\"")), 0);
    let (fs, _, _) = sum.loads(&m, &poses, &o);
    let (fv, _, _) = vector.loads(&m, &poses, &o);
    assert!(
        fs[1] > 0.0 && fv[1] < 0.01 * fs[1],
        "sum {fs:?}, vector {fv:?}"
    );
}

#[test]
fn weighted_defuzzification_grows_with_the_input_strength() {
    let text = with_key(&rule_text(), "defuzzify", "\"weighted\"");
    let paper = parse(&paper_text(&text));
    assert_eq!(paper.defuzzify, Defuzzify::Weighted);
    let b = paper.input.iter().find(|(n, _)| n == "B").unwrap().1;
    // T1 up set B's ramp (T2 = T3 = 0): R3 fires ever harder and its knee correction
    // grows with it; the clipped-set centroid stays at PM's centre however weakly R3 fires.
    let ramp: Vec<f64> = (1..=10)
        .map(|k| b.a + (b.b - b.a) * k as f64 / 10.0)
        .collect();
    let knee: Vec<f64> = ramp
        .iter()
        .map(|&t| paper.infer([t, 0.0, 0.0]).dtheta[3])
        .collect();
    assert!(knee.windows(2).all(|w| w[1] > w[0]), "{knee:?}");
    assert!(knee[0] > 0.0);
    let centroid = parse(&paper_text(&with_key(
        &rule_text(),
        "defuzzify",
        "\"centroid\"",
    )));
    let c: Vec<f64> = ramp
        .iter()
        .map(|&t| centroid.infer([t, 0.0, 0.0]).dtheta[3])
        .collect();
    assert!(c.windows(2).all(|w| (w[1] - w[0]).abs() < 1e-9), "{c:?}");
    assert!(c[0] > knee[0], "{c:?} {knee:?}");
    // The whole base: as one bar's torque grows from nothing to past B, the correction of
    // the joints that answer it never falls and ends larger than it began.
    let full = parse(&text);
    let top = b.b * 1.5;
    for (bar, joint) in [(0, 3), (1, 1), (2, 0)] {
        let out: Vec<f64> = (0..=60)
            .map(|k| {
                let mut t = [0.0; 3];
                t[bar] = top * k as f64 / 60.0;
                full.infer(t).dtheta[joint]
            })
            .collect();
        assert!(
            out.windows(2).all(|w| w[1] >= w[0] - 1e-12),
            "bar {bar}: {out:?}"
        );
        assert!(out[60] > 0.05 && out[0].abs() < 1e-12, "bar {bar}: {out:?}");
    }
}

/// What a run's second grade did: per rule the ticks it fired in and its strength sum;
/// per compliance tick the bar torques, the limb's clearance and the clock's rate.
#[derive(Default)]
struct Firing {
    rules: BTreeMap<String, (usize, f64)>,
    torque: Vec<[f64; 3]>,
    clearance: Vec<f64>,
    rate: Vec<f64>,
    /// m, the smallest robot–obstacle clearance (physical) in ticks the second grade
    /// was on, and in every tick.
    closest_on: f64,
    closest: f64,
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
        let here = tick.clearance.map_or(f64::INFINITY, |c| c.distance);
        self.closest = self.closest.min(here);
        for t in &tick.output.report.telemetry {
            if matches!(t, Telemetry::Compliance(_)) {
                self.closest_on = self.closest_on.min(here);
            }
            if let Telemetry::Compliance(c) = t {
                self.torque.push(c.torque);
                self.clearance.push(c.clearance);
                self.rate.push(c.rate);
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
    failed: Vec<String>,
    min_clearance: f64,
    firing: Firing,
}

/// A variant of the second grade: its rule file's text and whether the clock slows.
struct Variant {
    name: &'static str,
    rules: String,
    slowdown: bool,
}

/// The three variants of the bundled rule file.
fn variants() -> Vec<Variant> {
    let text = rule_text();
    vec![
        Variant {
            name: "(a) paper R1-R3 + all-ZE",
            rules: paper_text(&text),
            slowdown: true,
        },
        Variant {
            name: "(b) whole base",
            rules: text.clone(),
            slowdown: true,
        },
        Variant {
            name: "(c) whole base, no clock slow-down",
            rules: text,
            slowdown: false,
        },
    ]
}

/// `scenario` (a file under the repository) with `rules` as its rule file and the clock
/// slow-down as `slowdown` says.
fn scenario(scenario: &str, rules: &Path, slowdown: bool) -> Scenario {
    let path = root().join(scenario);
    let mut sc = Scenario::load(&path).expect("scenario");
    if !slowdown {
        let mut doc: toml::Table = sc.text.parse().unwrap();
        let tg = doc["task"]["two_grade"].as_table().unwrap().clone();
        let mut tg = tg;
        tg.insert("clock_slowdown".into(), toml::Value::Boolean(false));
        doc["task"].as_table_mut().unwrap()["two_grade"] = toml::Value::Table(tg);
        sc = Scenario::parse(&path, toml::to_string(&doc).unwrap()).expect("variant");
    }
    sc.task.compliance.as_mut().unwrap().rules = rules.display().to_string();
    sc
}

/// Runs `variant` on `file` for `seeds`, in parallel.
fn measure(file: &str, v: &Variant, seeds: &[u64]) -> Vec<Outcome> {
    let dir = std::env::temp_dir().join(format!("trilimb-rules-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rules = dir.join(format!("{:x}.toml", digest(&v.rules)));
    std::fs::write(&rules, &v.rules).unwrap();
    parse(&v.rules);
    let sc = scenario(file, &rules, v.slowdown);
    let m = RobotModel::load(&sc.model_path).unwrap();
    let outs = seeds
        .par_iter()
        .map(|&seed| {
            let mut firing = Firing {
                closest_on: f64::INFINITY,
                closest: f64::INFINITY,
                ..Firing::default()
            };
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
                failed: r.verdict.failed().map(|c| c.name.clone()).collect(),
                min_clearance: r.metrics.min_clearance,
                firing,
            }
        })
        .collect();
    let _ = std::fs::remove_file(&rules);
    outs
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

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// One table row: passed (with the Wilson 95% interval), clearance, ticks, slow-down,
/// firings.
fn row(name: &str, outs: &[Outcome]) -> String {
    let (k, n) = (passed(outs) as u64, outs.len() as u64);
    let (lo, hi) = trilimb::batch::sweep::wilson(k, n);
    let mut clear: Vec<f64> = outs.iter().map(|o| o.min_clearance * 1e3).collect();
    let ticks = outs.iter().map(|o| o.firing.torque.len()).sum::<usize>();
    let slowed = outs
        .iter()
        .flat_map(|o| &o.firing.rate)
        .filter(|&&r| r < 1.0)
        .count();
    let stopped = outs
        .iter()
        .flat_map(|o| &o.firing.rate)
        .filter(|&&r| r == 0.0)
        .count();
    let fired: Vec<String> = totals(outs)
        .iter()
        .map(|(r, (n, s))| format!("{r}: {n}, {s:.1}"))
        .collect();
    let mut failed: BTreeMap<&str, usize> = BTreeMap::new();
    for f in outs.iter().flat_map(|o| &o.failed) {
        *failed.entry(f).or_default() += 1;
    }
    format!(
        "| {name} | {k}/{n} ({:.1}-{:.1}%) | {:.1} [{:.1}-{:.1}] | {:.0} | {slowed} / {stopped} | {} | {failed:?} |",
        lo * 100.0,
        hi * 100.0,
        quantile(&mut clear, 0.5),
        quantile(&mut clear, 0.0),
        quantile(&mut clear, 1.0),
        ticks as f64 / n as f64,
        fired.join("; ")
    )
}

fn header() {
    println!("| variant | passed (95% Wilson) | min clearance mm, median [min-max] | compliance ticks / run | ticks slowed / stopped | firings (ticks, strength sum) | failed criteria |");
    println!("|---|---|---|---|---|---|---|");
}

/// The bar torques of every compliance tick: per bar, quantiles; per clearance band, the
/// median of the largest bar torque.
fn torque_table(outs: &[Outcome]) {
    println!("| bar | ticks | p10 | p50 | p90 | p99 | max |");
    println!("|---|---|---|---|---|---|---|");
    for (bar, name) in ["T1 shank", "T2 thigh", "T3 coxa"].iter().enumerate() {
        let mut v: Vec<f64> = outs
            .iter()
            .flat_map(|o| o.firing.torque.iter().map(|t| t[bar]))
            .collect();
        let n = v.len();
        println!(
            "| {name} | {n} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            quantile(&mut v, 0.1),
            quantile(&mut v, 0.5),
            quantile(&mut v, 0.9),
            quantile(&mut v, 0.99),
            quantile(&mut v, 1.0)
        );
    }
    println!("| limb clearance (mm) | ticks | median T1 | median T2 | median T3 | median max(T) |");
    println!("|---|---|---|---|---|---|");
    for (lo, hi) in [
        (30.0, 1e9),
        (25.0, 30.0),
        (20.0, 25.0),
        (15.0, 20.0),
        (12.0, 15.0),
        (10.0, 12.0),
        (8.0, 10.0),
        (0.0, 8.0),
    ] {
        let ts: Vec<[f64; 3]> = outs
            .iter()
            .flat_map(|o| o.firing.torque.iter().zip(&o.firing.clearance))
            .filter(|(_, &c)| c * 1e3 >= lo && c * 1e3 < hi)
            .map(|(t, _)| *t)
            .collect();
        if ts.is_empty() {
            println!("| {lo}-{hi} | 0 | | | | |");
            continue;
        }
        let med = |f: &dyn Fn(&[f64; 3]) -> f64| {
            let mut v: Vec<f64> = ts.iter().map(f).collect();
            quantile(&mut v, 0.5)
        };
        println!(
            "| {lo}-{hi} | {} | {:.3} | {:.3} | {:.3} | {:.3} |",
            ts.len(),
            med(&|t| t[0]),
            med(&|t| t[1]),
            med(&|t| t[2]),
            med(&|t| t[0].max(t[1]).max(t[2]))
        );
    }
}

#[test]
fn the_three_variants_on_climb_wall_sudden_obstacle() {
    let file = "worlds/climb_wall_sudden_obstacle.toml";
    let results: Vec<(&'static str, Vec<Outcome>)> = variants()
        .iter()
        .map(|v| (v.name, measure(file, v, &SEEDS)))
        .collect();
    header();
    for (name, outs) in &results {
        println!("{}", row(name, outs));
    }
    for (name, outs) in &results {
        let mut on: Vec<f64> = outs.iter().map(|o| o.firing.closest_on * 1e3).collect();
        let mut all: Vec<f64> = outs.iter().map(|o| o.firing.closest * 1e3).collect();
        println!(
            "{name}: closest (physical) while the second grade is on: median {:.1} mm [{:.1}-{:.1}]; in the whole run: median {:.1} mm [{:.1}-{:.1}]",
            quantile(&mut on, 0.5), quantile(&mut on, 0.0), quantile(&mut on, 1.0),
            quantile(&mut all, 0.5), quantile(&mut all, 0.0), quantile(&mut all, 1.0)
        );
    }
    println!("bar torques of the whole base (b):");
    torque_table(&results[1].1);
    let (paper, full, no_clock) = (&results[0].1, &results[1].1, &results[2].1);
    // The whole base passes every seed, as before the calibration.
    assert_eq!(passed(full), SEEDS.len());
    // The paper's rules alone avoid less than the whole base: the situations R1-R3 name
    // cover little of this scenario (which of them fire depends on the first grade's
    // path: with the Steps 1-6 first grade none of R0-R3 fires on these seeds; README).
    assert!(passed(paper) < passed(full));
    // The slow-down decides nothing here: without it every run ends as with it.
    for (a, b) in full.iter().zip(no_clock) {
        assert_eq!(a.passed, b.passed);
    }
    // Without the slow-down the clock never runs slower for clearance's sake than the
    // approach and surface waits make it.
    let slowed = |outs: &[Outcome]| -> usize {
        outs.iter()
            .flat_map(|o| o.firing.rate.iter())
            .filter(|&&r| r > 0.0 && r < 1.0)
            .count()
    };
    assert_eq!(slowed(no_clock), 0);
}

#[test]
#[ignore = "minutes: the variants on the randomised sweep (TRILIMB_RUNS, default 50)"]
fn the_three_variants_on_the_randomised_sweep() {
    let runs: u64 = std::env::var("TRILIMB_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(50);
    let seeds: Vec<u64> = (0..runs).collect();
    let file = "worlds/sweeps/climb_wall_sudden_obstacle.toml";
    header();
    for v in variants() {
        let outs = measure(file, &v, &seeds);
        println!("{}", row(v.name, &outs));
        assert_eq!(outs.len(), seeds.len());
    }
}

#[test]
#[ignore = "minutes: the whole base with eq. 14's other resultant and defuzzification, seeds 0..=9"]
fn the_resultant_and_defuzzification_choices_on_climb_wall_sudden_obstacle() {
    let file = "worlds/climb_wall_sudden_obstacle.toml";
    let text = rule_text();
    header();
    // The bundled choice (sum, centroid) is the whole base of the test above.
    for (resultant, defuzzify) in [
        ("vector", "centroid"),
        ("sum", "weighted"),
        ("vector", "weighted"),
    ] {
        let v = Variant {
            name: "choice",
            rules: with_key(
                &with_key(&text, "resultant", &format!("\"{resultant}\"")),
                "defuzzify",
                &format!("\"{defuzzify}\""),
            ),
            slowdown: true,
        };
        let outs = measure(file, &v, &SEEDS);
        println!(
            "{}",
            row(&format!("whole base, {resultant}, {defuzzify}"), &outs)
        );
        assert_eq!(outs.len(), SEEDS.len());
    }
}

/// A name for a variant's rule file (variants run one after another; equal texts may
/// share one).
fn digest(text: &str) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    text.hash(&mut h);
    h.finish()
}
