//! The work a search does, counted where it is done: forward kinematics, leg IK, validity
//! checks, geometry queries and fuzzy inferences. The planning clock
//! (`crate::run`'s modelled clock) turns a search's counts into simulated time with
//! [`WorkCosts`], so how long a method thinks is part of the run, the same on every machine
//! and for every seed.
//!
//! The counters are per thread: a run and its searches run on one thread (a sweep runs
//! several runs in parallel, each on its own), so a run reads only its own work.

use std::cell::Cell;

/// Counts of the primitive operations a search did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Work {
    /// Forward kinematics of the whole robot ([`crate::kin::forward`]).
    pub forward: u64,
    /// Leg inverse kinematics solves ([`crate::kin::leg_ik`]).
    pub ik: u64,
    /// Validity checks of a posed robot ([`crate::kin::check::Checker::check_poses`]).
    pub checks: u64,
    /// Shape-to-shape and point-to-shape distance queries (the checker's, the
    /// compliance's contact spheres, the GA's obstacle term).
    pub distances: u64,
    /// Fuzzy inferences of the second grade (one per joint correction).
    pub inferences: u64,
}

impl Work {
    /// The work done since `earlier` (a snapshot taken before).
    pub fn since(self, earlier: Work) -> Work {
        Work {
            forward: self.forward - earlier.forward,
            ik: self.ik - earlier.ik,
            checks: self.checks - earlier.checks,
            distances: self.distances - earlier.distances,
            inferences: self.inferences - earlier.inferences,
        }
    }

    /// Whether nothing was counted.
    pub fn is_empty(&self) -> bool {
        *self == Work::default()
    }
}

/// What each counted operation costs the robot's computer (s), at `cpu_factor` 1.
///
/// Calibrated on this project's 2-core machine from the criterion benchmarks of the
/// operations themselves (`cargo bench --bench kinematics -- work/`), medians, December
/// 2026; `docs/results/2026-12-22-planning-clock.md` has the figures and the check of the
/// model against measured search times.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct WorkCosts {
    pub forward: f64,
    pub ik: f64,
    pub checks: f64,
    pub distances: f64,
    pub inferences: f64,
}

impl WorkCosts {
    /// The calibrated table.
    pub const CALIBRATED: WorkCosts = WorkCosts {
        forward: 1.0e-6,
        ik: 0.5e-6,
        checks: 2.0e-6,
        distances: 0.5e-6,
        inferences: 2.0e-6,
    };

    /// s of computing `w` takes.
    pub fn seconds(&self, w: &Work) -> f64 {
        w.forward as f64 * self.forward
            + w.ik as f64 * self.ik
            + w.checks as f64 * self.checks
            + w.distances as f64 * self.distances
            + w.inferences as f64 * self.inferences
    }
}

thread_local! {
    static WORK: Cell<Work> = const { Cell::new(Work {
        forward: 0,
        ik: 0,
        checks: 0,
        distances: 0,
        inferences: 0,
    }) };
}

/// The counts so far on this thread.
pub fn snapshot() -> Work {
    WORK.with(Cell::get)
}

fn add(f: impl FnOnce(&mut Work)) {
    WORK.with(|c| {
        let mut w = c.get();
        f(&mut w);
        c.set(w);
    });
}

/// Counts one forward kinematics.
pub fn forward() {
    add(|w| w.forward += 1);
}

/// Counts one leg IK solve.
pub fn ik() {
    add(|w| w.ik += 1);
}

/// Counts one validity check.
pub fn check() {
    add(|w| w.checks += 1);
}

/// Counts `n` distance queries.
pub fn distances(n: u64) {
    add(|w| w.distances += n);
}

/// Counts one fuzzy inference.
pub fn inference() {
    add(|w| w.inferences += 1);
}
