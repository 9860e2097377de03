//! A cup that grips where it already touches its plate (step_floor's re-attach, a cup put
//! on the wall, a re-grip in place) carries its share of the robot's weight, and its load
//! does not ring (issue 25 item 3).
//!
//! Statics: at rest, the forces the held cups take from their plates sum to the robot's
//! weight, computed here from the model's link masses and the scenario's gravity (not from
//! a cup reading). Ringing: no held cup's normal load moves more than [`RING_PP`] peak to
//! peak within any [`RING_WINDOW`] at rest, read at every physics step (a 48 Hz ring of
//! ±14 N is what the bug gave).

use nalgebra::Vector3;
use std::path::Path;
use trilimb::model::RobotModel;
use trilimb::run::{run_observed, Event, EventKind, RunObserver, RunOptions, Snapshot, WorldInfo};
use trilimb::scenario::Scenario;
use trilimb::sim::{CupState, Sim, SimCommand, SimEvent};
use trilimb::verdict::{Metrics, Status, Verdict};
use trilimb::world::CupMode;

/// Largest miss of the weight (fraction of it) at rest.
const WEIGHT_TOLERANCE: f64 = 0.05;
/// N, largest peak-to-peak of a held cup's normal load within one window at rest.
const RING_PP: f64 = 1.0;
/// s, the window the peak-to-peak is taken over (five periods of the 48 Hz ring; a 20 Hz
/// ring shows two periods).
const RING_WINDOW: f64 = 0.1;
/// s the commanded pose must stand still (and no cup event happen) before the robot counts
/// as at rest.
const SETTLE: f64 = 0.3;
/// s of rest every attach must be followed by, for the check to mean something.
const MIN_REST: f64 = 0.15;

/// One physics step (or control tick) as the check sees it.
struct Row {
    /// s
    time: f64,
    /// Whether the commanded pose (every servo setpoint) is the previous row's.
    still: bool,
    /// Held cups: limb index, world force on the cup (N) and its normal load (N, press
    /// positive).
    held: Vec<(usize, Vector3<f64>, f64)>,
}

/// The rows and the cup events (time, attach or not) of a run.
#[derive(Default)]
struct Record {
    rows: Vec<Row>,
    attaches: Vec<f64>,
    cup_events: Vec<f64>,
    last_setpoints: Vec<f64>,
}

impl RunObserver for Record {
    fn start(&mut self, _: &RobotModel, _: &Scenario, _: &WorldInfo, _: &Snapshot, _: u64) {}
    fn tick(&mut self, _: &RobotModel, t: &Snapshot) {
        let still = t.setpoints == self.last_setpoints.as_slice();
        self.last_setpoints = t.setpoints.to_vec();
        let held = t
            .cups
            .iter()
            .enumerate()
            .filter(|(_, c)| c.mode == CupMode::Attached)
            .map(|(i, c)| (i, c.load.force, c.load.press - c.load.pull))
            .collect();
        self.rows.push(Row {
            time: t.time,
            still,
            held,
        });
    }
    fn event(&mut self, e: &Event) {
        if let EventKind::Sim(s) = &e.kind {
            match s {
                SimEvent::CupAttached { .. } => {
                    self.attaches.push(e.time);
                    self.cup_events.push(e.time);
                }
                SimEvent::CupReleased { .. } | SimEvent::CupLost { .. } => {
                    self.cup_events.push(e.time)
                }
                _ => {}
            }
        }
    }
    fn finish(&mut self, _: &Verdict, _: &Metrics, _: f64) {}
}

/// The robot's weight (N, world) from the model's masses and the scenario's gravity.
fn weight(model: &RobotModel, sc: &Scenario) -> Vector3<f64> {
    Vector3::from(sc.world.gravity) * model.links.iter().map(|l| l.mass).sum::<f64>()
}

/// Checks statics and ringing at rest after every attach at `t > 0`; returns, per attach,
/// the worst weight miss (N) and the worst peak-to-peak (N), for the messages.
fn check(rec: &Record, w: Vector3<f64>, what: &str) -> Vec<(f64, f64, f64)> {
    // The time since which the commanded pose stands still (and no cup event happened).
    let mut still_since = f64::NEG_INFINITY;
    let mut rest = Vec::with_capacity(rec.rows.len());
    for r in &rec.rows {
        let last_event = rec
            .cup_events
            .iter()
            .copied()
            .filter(|&t| t <= r.time + 1e-9)
            .fold(f64::NEG_INFINITY, f64::max);
        if !r.still {
            still_since = r.time;
        }
        rest.push(r.time - still_since.max(last_event) >= SETTLE - 1e-9);
    }
    let mut out = Vec::new();
    let attaches: Vec<f64> = rec.attaches.iter().copied().filter(|&t| t > 0.0).collect();
    assert!(
        !attaches.is_empty(),
        "{what}: no cup attached during the run"
    );
    for &ta in &attaches {
        let next = rec
            .cup_events
            .iter()
            .copied()
            .find(|&t| t > ta + 1e-9)
            .unwrap_or(f64::INFINITY);
        let idx: Vec<usize> = (0..rec.rows.len())
            .filter(|&i| rest[i] && rec.rows[i].time > ta && rec.rows[i].time < next)
            .collect();
        let span = idx
            .last()
            .map(|&l| rec.rows[l].time - rec.rows[idx[0]].time)
            .unwrap_or(0.0);
        assert!(
            span >= MIN_REST,
            "{what}: the robot never rests {MIN_REST} s after the attach at {ta:.3} s ({span:.3} s)"
        );
        let mut worst_miss = 0.0f64;
        for &i in &idx {
            let r = &rec.rows[i];
            let sum: Vector3<f64> = r.held.iter().map(|h| h.1).sum();
            let miss = (sum + w).norm();
            worst_miss = worst_miss.max(miss);
            assert!(
                miss <= WEIGHT_TOLERANCE * w.norm(),
                "{what}: at {:.3} s (attach at {ta:.3} s) the held cups carry {:.2} N \
                 (vertical {:.2} N) of the robot's {:.2} N weight: {:.2} N missing",
                r.time,
                sum.norm(),
                -sum.dot(&w.normalize()),
                w.norm(),
                miss
            );
        }
        let mut worst_pp = 0.0f64;
        for (k, &i) in idx.iter().enumerate() {
            let t0 = rec.rows[i].time;
            for (c, _, _) in &rec.rows[i].held {
                let vals = idx[k..]
                    .iter()
                    .take_while(|&&j| rec.rows[j].time - t0 <= RING_WINDOW + 1e-9)
                    .filter_map(|&j| rec.rows[j].held.iter().find(|h| h.0 == *c).map(|h| h.2));
                let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(v), b.max(v))
                });
                let pp = hi - lo;
                worst_pp = worst_pp.max(pp);
                assert!(
                    pp <= RING_PP,
                    "{what}: cup #{c}'s normal load moves {pp:.2} N peak to peak within \
                     {RING_WINDOW} s from {t0:.3} s (attach at {ta:.3} s; bound {RING_PP} N)"
                );
            }
        }
        out.push((ta, worst_miss, worst_pp));
    }
    out
}

fn scenario(name: &str) -> (RobotModel, Scenario) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("worlds/{name}.toml"));
    let mut sc = Scenario::load(&path).expect("scenario loads");
    // The observer sees every physics step.
    sc.sim.control_rate = 1.0 / sc.sim.dt;
    let model = RobotModel::load(&sc.model_path).expect("model loads");
    (model, sc)
}

fn run_and_check(name: &str) {
    let (model, sc) = scenario(name);
    let mut rec = Record::default();
    let r = run_observed(&model, &sc, &RunOptions::default(), &mut rec);
    assert_eq!(r.verdict.status, Status::Pass, "{name}: {:?}", r.verdict);
    let figures = check(&rec, weight(&model, &sc), name);
    for (ta, miss, pp) in figures {
        println!("{name}: attach at {ta:.3} s: weight miss {miss:.3} N, ring p-p {pp:.3} N");
    }
}

/// step_floor puts cup a down on the floor, where it rests while the vacuum builds.
#[test]
fn step_floor_reattached_cup_carries_its_share_without_ringing() {
    run_and_check("step_floor");
}

/// climb_wall's cup a touches the wall before it grips.
#[test]
fn climb_wall_cup_on_the_wall_carries_its_share_without_ringing() {
    run_and_check("climb_wall");
}

/// A cup let go and gripped again where it rests (a re-grip in place), read at every
/// physics step straight off the simulation.
#[test]
fn a_cup_regripped_where_it_rests_carries_its_share_without_ringing() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml");
    let sc = Scenario::load(&path).expect("stand.toml");
    let model = RobotModel::load(&sc.model_path).expect("model");
    let mut sim = Sim::new(&model, &sc);
    let per_s = (1.0 / sc.sim.dt).round() as usize;
    let steps = |sim: &mut Sim, n: usize| (0..n).for_each(|_| sim.step(&model));
    steps(&mut sim, per_s / 2);
    sim.queue(SimCommand::ReleaseCup(0));
    steps(&mut sim, per_s / 2);
    assert_eq!(sim.cups_holding(), 2, "cup a let go");
    sim.queue(SimCommand::ArmCup(0));
    let mut rec = Record::default();
    for _ in 0..3 * per_s {
        sim.step(&model);
        for (t, e) in sim.take_events() {
            rec.event(&Event {
                time: t,
                kind: EventKind::Sim(e),
            });
        }
        let held = sim
            .cups()
            .iter()
            .enumerate()
            .filter(|(_, c)| matches!(c.state, CupState::Attached { .. }))
            .map(|(i, c)| (i, c.load.force, c.load.press - c.load.pull))
            .collect();
        rec.rows.push(Row {
            time: sim.time(),
            // No worm target changes: the commanded pose stands still throughout.
            still: true,
            held,
        });
    }
    assert_eq!(sim.cups_holding(), 3, "cup a gripped again");
    for (ta, miss, pp) in check(&rec, weight(&model, &sc), "re-grip") {
        println!("re-grip: attach at {ta:.3} s: weight miss {miss:.3} N, ring p-p {pp:.3} N");
    }
}
