//! The perception stage: what the planners learn of the obstacles. An obstacle is known
//! `latency` s after it appeared; from then on, every control tick, perception reports its
//! pose and velocity as they were one latency ago (SPEC §3), so a moving obstacle is seen
//! moving, late. It is forgotten when it vanishes.

use crate::kin::check::KnownObstacle;
use crate::sim::Sim;
use nalgebra::{Isometry3, Vector3};
use std::collections::VecDeque;

/// One obstacle's state at a control tick.
#[derive(Debug, Clone, Copy)]
struct Sample {
    t: f64,
    pose: Isometry3<f64>,
    velocity: Vector3<f64>,
}

/// What perception has reported, and the history it reports from.
#[derive(Debug, Clone, Default)]
pub(super) struct Perception {
    latency: f64,
    /// Per obstacle (the run's list): its states while present, oldest first.
    history: Vec<VecDeque<Sample>>,
    known: Vec<KnownObstacle>,
}

/// What changed in a tick's perception.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Change {
    /// Obstacles known from this tick on.
    pub appeared: Vec<String>,
    /// The set of known obstacles changed (one appeared or vanished).
    pub set: bool,
    /// A known obstacle's reported pose changed.
    pub moved: bool,
}

impl Perception {
    pub(super) fn new(latency: f64) -> Perception {
        Perception {
            latency,
            ..Perception::default()
        }
    }

    /// The obstacles known now, as perceived.
    pub(super) fn known(&self) -> &[KnownObstacle] {
        &self.known
    }

    /// Records this tick's obstacle states and updates what is known.
    pub(super) fn update(&mut self, sim: &Sim) -> Change {
        let t = sim.time();
        let obstacles = sim.obstacles();
        self.history.resize_with(obstacles.len(), VecDeque::new);
        let mut change = Change::default();
        let mut known = Vec::new();
        for (i, o) in obstacles.iter().enumerate() {
            let h = &mut self.history[i];
            let Some((pose, velocity)) = sim.obstacle_state(i) else {
                h.clear();
                continue;
            };
            h.push_back(Sample { t, pose, velocity });
            // Keep the newest sample at least one latency old, and everything after it.
            while h.len() > 1 && h[1].t <= t - self.latency + 1e-9 {
                h.pop_front();
            }
            let Some(at) = o.spawned_at else { continue };
            if t + 1e-9 < at + self.latency {
                continue;
            }
            let seen = h
                .iter()
                .rev()
                .find(|s| s.t <= t - self.latency + 1e-9)
                .unwrap_or(&h[0]);
            let k = KnownObstacle {
                name: o.spec.name.clone(),
                shape: o.shape(),
                pose: o.shape_pose(&seen.pose),
                velocity: seen.velocity,
            };
            match self.known.iter().find(|p| p.name == k.name) {
                None => change.appeared.push(k.name.clone()),
                Some(p) => {
                    change.moved |= p.pose != k.pose;
                }
            }
            known.push(k);
        }
        let names = |v: &[KnownObstacle]| v.iter().map(|o| o.name.clone()).collect::<Vec<_>>();
        change.set = names(&known) != names(&self.known);
        self.known = known;
        change
    }
}
