//! A digest of every bundled scenario's run: the bits of every link pose and joint
//! reading at every control tick, hashed, with the verdict. Two builds that print the same
//! lines ran the same physics bit for bit, with the same figures (the metrics but the planners' wall-clock times, printed) (README, "Speed": how the rapier patch and the
//! limit rows were checked):
//! `cargo run --release --example physics_digest -- worlds/*.toml`.
use std::path::Path;
use trilimb::model::RobotModel;
use trilimb::run::{run_observed, Event, RunObserver, RunOptions, Snapshot, WorldInfo};
use trilimb::scenario::Scenario;
use trilimb::verdict::{Metrics, Verdict};

/// FNV-1a over 64-bit words.
#[derive(Default)]
struct Digest {
    hash: u64,
    ticks: u64,
    /// The run's figures, as JSON.
    metrics: String,
}

impl Digest {
    fn word(&mut self, w: u64) {
        for b in w.to_le_bytes() {
            self.hash ^= u64::from(b);
            self.hash = self.hash.wrapping_mul(0x100_0000_01b3);
        }
    }
}

impl RunObserver for Digest {
    fn start(&mut self, _: &RobotModel, _: &Scenario, _: &WorldInfo, first: &Snapshot, _: u64) {
        self.hash = 0xcbf2_9ce4_8422_2325;
        self.tick_words(first);
    }
    fn tick(&mut self, _: &RobotModel, tick: &Snapshot) {
        self.ticks += 1;
        self.tick_words(tick);
    }
    fn event(&mut self, _: &Event) {}
    fn finish(&mut self, _: &Verdict, metrics: &Metrics, time: f64) {
        self.word(time.to_bits());
        // The planners' wall-clock times are the one figure that differs between runs.
        let mut m = metrics.clone();
        m.plan_times.clear();
        self.metrics = serde_json::to_string(&m).expect("metrics serialize");
    }
}

impl Digest {
    fn tick_words(&mut self, s: &Snapshot) {
        self.word(s.time.to_bits());
        for p in s.link_poses {
            for x in p.translation.vector.iter().chain(p.rotation.coords.iter()) {
                self.word(x.to_bits());
            }
        }
        for j in s.joints {
            for x in [j.q, j.qd, j.torque] {
                self.word(x.to_bits());
            }
        }
    }
}

fn main() {
    for arg in std::env::args().skip(1) {
        let sc = Scenario::load(Path::new(&arg)).expect("scenario");
        let model = RobotModel::load(&sc.model_path).expect("model");
        let mut d = Digest::default();
        let r = run_observed(&model, &sc, &RunOptions::default(), &mut d);
        println!(
            "{arg}: {:?}, {} ticks, digest {:016x}\n  {}",
            r.verdict.status, d.ticks, d.hash, d.metrics
        );
    }
}
